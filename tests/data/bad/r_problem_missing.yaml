name: r
problem: ../nowhere/missing.yaml
start: [0, 0, 0]
waypoints:
  - {x: 1}
