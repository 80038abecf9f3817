name: r
problem: base_problem.yaml
start: {x: 0, y: 0}
waypoints:
  - {x: 1}
