name: r
problem: base_problem.yaml
parameters:
  l: 0.4
  q: 1.0
start: [0, 0, 0]
waypoints:
  - {x: 1}
