# Step-length rule halving and doubling factors (docs/section4.md) on the far-then-close path of
# configs/ablation/car_far_close_rule.yaml (kinematic car, iterated LS, D1 = 1, ceiling D1).
# The paper's factors are 2 and 2.
name: step_rule_factors_car
description: Kinematic car far-then-close path, step rule shrink x grow factors
base: ../ablation/car_far_close_rule.yaml
mode: grid
parameters:
  segmenter.shrink_factor: [1.5, 2.0, 4.0]
  segmenter.grow_factor: [1.5, 2.0, 4.0]
output: results/sweeps/step_rule_factors_car
workers: 1
