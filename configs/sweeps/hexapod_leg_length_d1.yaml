# Hexapod: leg moment arm l x initial critical distance D1 of the step-length rule, on the short
# curved path of hexapod_short.yaml (paper's improved method, one LS pass per sub-segment).
name: hexapod_leg_length_d1
description: Hexapod, leg length l x step-rule D1 on a short curved path
base: hexapod_short.yaml
mode: grid
parameters:
  problem_parameters.l: [0.3, 0.5, 0.7]
  segmenter.initial_distance: [0.15, 0.25, 0.4]
output: results/sweeps/hexapod_leg_length_d1
