# Step-length rule defaults (docs/section4.md): initial distance D1 x floor D_min on the short
# curved hexapod path, tangent orientation (paper's improved method, one LS pass per sub-segment).
# The default floor is D1/8; the committed hexapod runs use D1 = 0.25 (floor 0.03125).
name: step_rule_hexapod_tangent
description: Hexapod (tangent orientation), step rule D1 x floor D_min, one LS pass per sub-segment
base: hexapod_tangent_short.yaml
mode: grid
parameters:
  segmenter.initial_distance: [0.125, 0.25, 0.5, 1.0]
  segmenter.min_distance: [0.015625, 0.03125, 0.0625, 0.125]
output: results/sweeps/step_rule_hexapod_tangent
workers: 1
