name: r
problem: base_problem.yaml
start: [0, 0, 0]
waypoints:
  - {x: 1, t: 2.0}
  - {x: 2, t: 3.0}
  - {x: 3, t: 3.0}
