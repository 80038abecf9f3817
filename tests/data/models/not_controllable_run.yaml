name: not_controllable_run
problem: not_controllable.yaml
start: [0, 0]
waypoints:
  - [1, 1]
