# Comparison on the unicycle: 50 seeded goals within 0.5 of (0, 0.5, 0) (sideways moves).
name: unicycle
problem: ../../problems/unicycle.yaml
start: {x: 0, y: 0, th: 0}
waypoints:
  - {x: 0, y: 0.5, th: 0}
planner: {order: 2, tolerance: 1.0e-9, max_iterations: 20}
refine: {intervals_per_segment: 4}
compare: {goals: 50, seed: 1, radius: 0.5, initial_distance: 0.25, objective: effort, peer: ocp_unicycle, peer_duration: 5.0, timing_repeats: 3}
