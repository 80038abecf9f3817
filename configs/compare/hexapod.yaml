# Comparison on the hexapod: 50 seeded goals within 0.2 of (0.25, 0.2, 0.1) on the bottom stratum S12.
name: hexapod
problem: ../../problems/hexapod.yaml
start: {x: 0, y: 0, th: 0, phi1: 0, phi2: 0, h1: 0, h2: 0}
waypoints:
  - {x: 0.25, y: 0.2, th: 0.1}
planner: {order: 2, tolerance: 1.0e-9, max_iterations: 20}
gait: {lift_height: 0.05, lift_duration: 0.1, avoid_strata: [S0]}
refine: {intervals_per_segment: 4, lift_clearance: 0.05}  # legs lifted as high as the LS gait lifts them
compare: {goals: 50, seed: 3, radius: 0.2, initial_distance: 0.2, objective: effort, timing_repeats: 3}
