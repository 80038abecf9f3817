# Unicycle: LS order k x seeded goals around the parallel-parking goal (0, 1, 0) of
# configs/unicycle.yaml (each goal moves x, y and th by up to +-0.5).
name: unicycle_order_goals
description: Unicycle parallel parking, order k 2..3 x 6 seeded goals
base: ../unicycle.yaml
mode: grid
parameters:
  planner.order: [2, 3]
goals: {count: 6, seed: 1, radius: 0.5, waypoint: 0, states: [x, y, th]}
output: results/sweeps/unicycle_order_goals
