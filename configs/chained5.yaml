# Chained form, 5 states: nilpotent of step 4 (order 4 is exact in one pass).
name: chained5
problem: ../problems/chained5.yaml
start: [0, 0, 0, 0, 0]
waypoints:
  - [0.5, -0.3, 0.2, -0.1, 0.05]
planner: {order: 4, tolerance: 1.0e-9, max_iterations: 3}
