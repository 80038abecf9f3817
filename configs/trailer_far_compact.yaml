# The trailer_far run compacted: the LS plan (about 5350 segments, 2650 s when TOPPRA runs it under
# the limits) re-cut into 24 pieces, refined for minimum time under the same limits and retimed.
name: trailer_far_compact
problem: ../problems/trailer.yaml
start: {x: 0, y: 0, th0: 0, th1: 0}
waypoints:
  - {x: 0, y: 1.5, th0: 0, th1: 0}
planner: {order: 3, tolerance: 1.0e-9, max_iterations: 20}
refine: {objective: time, coarse_mesh: 24, intervals_per_segment: 1, max_iterations: 1000}
timing: {mode: time_optimal}
