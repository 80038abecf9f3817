name: r
problem: base_problem.yaml
start: [0, 0, 0]
waypoints:
  - {x: 1, t: -1}
