# Kinematic car: a sideways move with a heading change (needs brackets of order 3).
name: kinematic_car
problem: ../problems/kinematic_car.yaml
start: {x: 0, y: 0, phi: 0, th: 0}
waypoints:
  - {x: 0.5, y: 0.5, phi: 0, th: 0.3}
planner: {order: 3, tolerance: 1.0e-9, max_iterations: 20}
