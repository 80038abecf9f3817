# Brockett integrator: nilpotent of step 2, so one LS pass with order 2 is exact.
name: brockett
problem: ../problems/brockett.yaml
start: {x1: 0, x2: 0, x3: 0}
waypoints:
  - {x1: 0.5, x2: -0.3, x3: 0.8}
  - {x1: -0.2, x2: 0.4, x3: -0.5}
planner: {order: 2, tolerance: 1.0e-9, max_iterations: 3}
