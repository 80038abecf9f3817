# Comparison on the kinematic car: 50 seeded goals within 0.3 of (0.5, 0.3, 0, 0.2).
name: kinematic_car
problem: ../../problems/kinematic_car.yaml
start: {x: 0, y: 0, phi: 0, th: 0}
waypoints:
  - {x: 0.5, y: 0.3, phi: 0, th: 0.2}
planner: {order: 3, tolerance: 1.0e-9, max_iterations: 20}
refine: {intervals_per_segment: 4}
compare: {goals: 50, seed: 2, radius: 0.3, initial_distance: 0.3, objective: effort, peer: flatsys_car, peer_duration: 5.0}
