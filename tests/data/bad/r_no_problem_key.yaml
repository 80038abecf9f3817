name: r
start: [0, 0, 0]
waypoints:
  - {x: 1}
