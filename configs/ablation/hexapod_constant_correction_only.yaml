# Hexapod, constant orientation, as the paper's method without improvement (Fig. 4): one LS pass per described segment, planned from the described points.
name: hexapod_constant_ablation_correction_only
problem: ../../problems/hexapod.yaml
start: {x: 0, y: 0, th: 0, phi1: 0, phi2: 0, h1: 0, h2: 0}
waypoints:
  - {x: 0.2500, y: 0.2296, th: 0.0000, t: 2.0}
  - {x: 0.5000, y: 0.4243, th: 0.0000, t: 4.0}
  - {x: 0.7500, y: 0.5543, th: 0.0000, t: 6.0}
  - {x: 1.0000, y: 0.6000, th: 0.0000, t: 8.0}
  - {x: 1.2500, y: 0.5543, th: 0.0000, t: 10.0}
  - {x: 1.5000, y: 0.4243, th: 0.0000, t: 12.0}
  - {x: 1.7500, y: 0.2296, th: 0.0000, t: 14.0}
  - {x: 2.0000, y: 0.0000, th: 0.0000, t: 16.0}
  - {x: 2.2500, y: -0.2296, th: 0.0000, t: 18.0}
  - {x: 2.5000, y: -0.4243, th: 0.0000, t: 20.0}
  - {x: 2.7500, y: -0.5543, th: 0.0000, t: 22.0}
  - {x: 3.0000, y: -0.6000, th: 0.0000, t: 24.0}
planner: {order: 2, tolerance: 1.0e-2, max_iterations: 1}   # one pass; points are met approximately, as in the paper
segmenter: {step_rule: false, distance_correction: true, bisection: false}
gait: {lift_height: 0.05, lift_duration: 0.1, avoid_strata: [S0]}   # one tripod always on the ground
timing: {mode: prescribed, allow_violations: true}   # the paper's timing: its speed jumps break the acceleration limits (printed; report, timing.png)
