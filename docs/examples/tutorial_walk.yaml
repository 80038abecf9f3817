# Walk 0.1 forward, then 0.05 sideways (a Lie-bracket direction), legs back at their start angles.
name: tutorial_walk
problem: tutorial_walker.yaml
start: {x: 0, y: 0, th: 0, a1: 0, a2: 0, h1: 0, h2: 0}
waypoints:
  - {x: 0.1, y: 0.0, th: 0.0, a1: 0, a2: 0}
  - {x: 0.1, y: 0.05}
planner: {order: 2, tolerance: 1.0e-9, max_iterations: 20}
gait: {lift_height: 0.02, lift_duration: 0.1, avoid_strata: [S0]}   # one leg always down
