# Section-4 far-points case (docs/section4.md): kinematic car, described points farther apart than
# LS's critical distance (about 1 to 1.5 here), then close points, then a far point again.
# The paper's step-length rule (D1 = 1, floor D1/8, ceiling D1): halves D and inserts points before the far points, doubles D back on the close ones.
name: car_far_close_rule
problem: ../../problems/kinematic_car.yaml
start: {x: 0, y: 0, phi: 0, th: 0}
waypoints:
  - {x: 1.0000, y: 1.0000, phi: 0, th: 1.2000}   # far: 1.85 from the start
  - {x: 1.0109, y: 1.0280, phi: 0, th: 1.2000}   # close: 0.03 ahead along the heading
  - {x: 1.0217, y: 1.0559, phi: 0, th: 1.2000}   # close: 0.03 ahead along the heading
  - {x: 1.0326, y: 1.0839, phi: 0, th: 1.2000}   # close: 0.03 ahead along the heading
  - {x: 1.0435, y: 1.1118, phi: 0, th: 1.2000}   # close: 0.03 ahead along the heading
  - {x: 1.0544, y: 1.1398, phi: 0, th: 1.2000}   # close: 0.03 ahead along the heading
  - {x: 1.0652, y: 1.1678, phi: 0, th: 1.2000}   # close: 0.03 ahead along the heading
  - {x: 2.0652, y: 2.1678, phi: 0, th: 0.0000}   # far again: 1.85
planner: {order: 3, tolerance: 1.0e-9, max_iterations: 10}
segmenter: {step_rule: true, initial_distance: 1.0, distance_correction: true, bisection: false}
