name: r
problem: p_drift.yaml
start: [0, 0]
waypoints:
  - {x: 1}
