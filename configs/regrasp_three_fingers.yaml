# Three-finger regrasp of a pentagon (issue 15; docs/relocation.md, model B with three fingers).
# Fingers 1 and 2 start on faces 1 and 3 (a force-closure pair: their inward normals are 36 deg
# from opposite, within 2 atan(mu)), finger 3 on face 4. Step 1 moves the palm with all three
# fingers holding; then finger 3 scans face 4 and walks 4 -> 5 -> 1 across corners 45 and 51
# while fingers 1 and 2 hold the object in force closure; finger 3 ends on face 1 beside finger 1
# and the palm moves again.
# stratopt solve configs/regrasp_three_fingers.yaml   (writes results/regrasp_three_fingers/)
name: regrasp_three_fingers
problem: ../problems/regrasp_three_fingers.yaml
start: {x_p: 0.0, y_p: 0.0, th_p: 0.0, x_o: 0.05, y_o: 0.0, th_o: 0.0,
        x_1: 0.122812, y_1: 0.012, h_1: -0.01,
        x_2: -0.008906, y_2: 0.0427975, h_2: -0.01,
        x_3: -0.008906, y_3: -0.0427975, h_3: -0.01}
start_faces: {"1": "1", "2": "3", "3": "4"}
goal: {"1": "1", "2": "3", "3": "1"}
relocation_order: ["3"]
palm_goal: {x_p: 0.0, y_p: 0.2, th_p: 0.0}        # sideways: needs [g_v, g_w]
final_palm_goal: {x_p: 0.15, y_p: 0.25, th_p: 0.2}
belief:                              # believed object: the pentagon 4 % larger
  vertices: [[0.075724, -0.055017], [0.075724, 0.055017], [-0.028924, 0.089019],
             [-0.0936, 0.0], [-0.028924, -0.089019]]
options:
  grip_depth: 0.01
  gait_lift: 0.01
  standoff: 0.012
  probe_depth: 0.01
  scan_spacing: 0.01
  scan_points: 2
  corner_probes: 10
  probe_beyond: 0.015
  target_margin: 0.014
  collision_margin: 0.005
  lift_margin: 0.01
  min_force_closure_margin: 0.05
  obstacle_strategy: around
  speed: 0.05
  palm_order: 2
  tolerance: 1.0e-9
