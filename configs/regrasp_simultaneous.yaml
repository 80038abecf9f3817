# Regrasp with the step-5 collision branch resolved by SIMULTANEOUS relocation (issue 6 demo c;
# RELOCATION.md model B). Same object and start as configs/regrasp_collision.yaml: finger 2's target
# on face 2, just past corner 23, lies within finger_gap + collision_margin of finger 1 (on face 1,
# also to be relocated, onto face 4). Instead of moving finger 1 away first (alternate), both fingers
# leave the object and relocate at once through S_0 (no finger in contact, the object resting on the
# palm), on a synchronous schedule that keeps them finger_gap + collision_margin apart; the direct
# routes cut the object, so each is lifted over it (obstacle_strategy: over).
# stratopt solve configs/regrasp_simultaneous.yaml   (writes results/regrasp_simultaneous/)
name: regrasp_simultaneous
problem: ../problems/regrasp_collision.yaml
start: {x_p: 0.0, y_p: 0.0, th_p: 0.0, x_o: 0.06, y_o: 0.0, th_o: 0.0,
        x_1: 0.11, y_1: 0.06, h_1: -0.01, x_2: 0.01, y_2: 0.06, h_2: -0.01}
start_faces: {"1": "1", "2": "3"}
goal: {"1": "4", "2": "2"}
relocation_order: ["2", "1"]
palm_goal: {x_p: 0.1, y_p: 0.15, th_p: 0.0}
final_palm_goal: {x_p: 0.2, y_p: 0.2, th_p: 0.2}
belief: {A: 0.05, B: 0.075}
options:
  scan_spacing: 0.006
  scan_points: 1
  corner_probes: 10
  obstacle_strategy: over           # step 5 (obstacle): lift over the object first
  collision_strategy: simultaneous  # step 5 (finger collision): alternate | simultaneous | auto
  tolerance: 1.0e-9
