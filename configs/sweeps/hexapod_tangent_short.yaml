# Base run of the step-rule sweep, tangent orientation: the first four points of the curved path of
# configs/hexapod_tangent_paper_rule.yaml (the paper's improved method, Fig. 5: step-length rule,
# distance correction, one LS pass per sub-segment), shortened so that a sweep case takes seconds.
name: hexapod_tangent_short
problem: ../../problems/hexapod.yaml
start: {x: 0, y: 0, th: 0.7558, phi1: 0, phi2: 0, h1: 0, h2: 0}
waypoints:
  - {x: 0.2500, y: 0.2296, th: 0.7164, t: 2.0}
  - {x: 0.5000, y: 0.4243, th: 0.5878, t: 4.0}
  - {x: 0.7500, y: 0.5543, th: 0.3461, t: 6.0}
  - {x: 1.0000, y: 0.6000, th: 0.0000, t: 8.0}
planner: {order: 2, tolerance: 1.0e-2, max_iterations: 1}
segmenter: {step_rule: true, initial_distance: 0.25, distance_correction: true, bisection: false}
gait: {lift_height: 0.05, lift_duration: 0.1, avoid_strata: [S0]}
timing: {mode: prescribed}
