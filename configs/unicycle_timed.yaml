# Unicycle parallel parking, timed as fast as the limits of problems/unicycle.yaml allow (the minimum-time motion with continuous inputs). Not nilpotent: LS iterates
# from the reached point; the error per iteration is in the report.
name: unicycle_timed
problem: ../problems/unicycle.yaml
start: {x: 0, y: 0, th: 0}
waypoints:
  - {x: 0, y: 1, th: 0}
planner: {order: 3, tolerance: 1.0e-9, max_iterations: 20}
timing: {mode: time_optimal}
