# Chained form, 4 states: nilpotent of step 3 (order 3 is exact in one pass).
name: chained4
problem: ../problems/chained4.yaml
start: [0, 0, 0, 0]
waypoints:
  - [0.6, -0.4, 0.3, -0.2]
planner: {order: 3, tolerance: 1.0e-9, max_iterations: 3}
