# Regrasp with the step-5 collision and obstacle branches (issue 6 demo c; RELOCATION.md model B).
# The object is long (B = 0.08) and the fingertips wide (finger_gap 0.085): both fingers hold it high
# on faces 1 and 3 (y = 0.06). Finger 2's target on face 2, just past corner 23, lies within
# finger_gap + collision_margin of finger 1, so finger 1 gaits away on face 1 first (alternation);
# the direct relocation cuts the object and the strategy is to lift over it (h >= clearance).
# stratopt solve configs/regrasp_collision.yaml   (writes results/regrasp_collision/)
name: regrasp_collision
problem: ../problems/regrasp_collision.yaml
start: {x_p: 0.0, y_p: 0.0, th_p: 0.0, x_o: 0.06, y_o: 0.0, th_o: 0.0,
        x_1: 0.11, y_1: 0.06, h_1: -0.01, x_2: 0.01, y_2: 0.06, h_2: -0.01}
start_faces: {"1": "1", "2": "3"}
goal: {"1": "4", "2": "2"}
relocation_order: ["2", "1"]
palm_goal: {x_p: 0.1, y_p: 0.15, th_p: 0.0}
belief: {A: 0.05, B: 0.075}
options:
  scan_spacing: 0.006
  scan_points: 1
  corner_probes: 10
  obstacle_strategy: over           # step 5: lift over the object first (then go around)
  tolerance: 1.0e-9
