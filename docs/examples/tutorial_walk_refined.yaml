# The same walk with one LS pass per point (the paper's method), CasADi refinement to meet the
# points exactly, and the minimum-time motion under the walker's actuator limits.
name: tutorial_walk_refined
problem: tutorial_walker.yaml
start: {x: 0, y: 0, th: 0, a1: 0, a2: 0, h1: 0, h2: 0}
waypoints:
  - {x: 0.1, y: 0.0, th: 0.0, a1: 0, a2: 0}
  - {x: 0.1, y: 0.05}
planner: {order: 2, tolerance: 1.0e-2, max_iterations: 1}
gait: {lift_height: 0.02, lift_duration: 0.1, avoid_strata: [S0]}
refine: {enabled: true}
timing: {mode: time_optimal}
