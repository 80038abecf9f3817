# Tetrapod gait (three leg pairs, two always on the ground) along a quarter circle of radius 1,
# heading tangent to the path. Shows the stratified machinery on three contact groups.
name: tetrapod_arc
problem: ../problems/tetrapod.yaml
start: {x: 0, y: 0, th: 0, phi1: 0, phi2: 0, phi3: 0, h1: 0, h2: 0, h3: 0}
waypoints:
  - {x: 0.1951, y: 0.0192, th: 0.1963}
  - {x: 0.3827, y: 0.0761, th: 0.3927}
  - {x: 0.5556, y: 0.1685, th: 0.5890}
  - {x: 0.7071, y: 0.2929, th: 0.7854}
  - {x: 0.8315, y: 0.4444, th: 0.9817}
  - {x: 0.9239, y: 0.6173, th: 1.1781}
  - {x: 0.9808, y: 0.8049, th: 1.3744}
  - {x: 1.0000, y: 1.0000, th: 1.5708}
planner: {order: 2, tolerance: 1.0e-9, max_iterations: 20}
segmenter: {step_rule: true, initial_distance: 0.3, distance_correction: true}
gait: {lift_height: 0.04, lift_duration: 0.1, avoid_strata: [S1, S2, S3, S0]}   # two pairs always down
