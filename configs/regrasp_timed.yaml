# Regrasp across an edge (demo b, configs/regrasp.yaml) refined by CasADi and retimed time-optimally
# under the problem's `limits:` section (issue 6, item 5; stratopt.manipulation.postprocess). The
# planner's plan is demo b's; refinement.json, timing.json, timed_trajectory.csv and timing.png are
# added, with the report sections Refinement and Timing.
# stratopt solve configs/regrasp_timed.yaml   (writes results/regrasp_timed/)
name: regrasp_timed
problem: ../problems/regrasp.yaml
start: {x_p: 0.0, y_p: 0.0, th_p: 0.0, x_o: 0.08, y_o: 0.0, th_o: 0.0,
        x_1: 0.13, y_1: 0.0, h_1: -0.01, x_2: 0.03, y_2: 0.0, h_2: -0.01}
start_faces: {"1": "1", "2": "3"}
goal: {"1": "4", "2": "2"}           # final bottom stratum S_12^{42}: opposite faces again
relocation_order: ["2", "1"]
palm_goal: {x_p: 0.0, y_p: 0.3, th_p: 0.0}        # sideways: needs [g_v, g_w]
object_twist: {v_x: 0.0, v_y: 0.0, omega: 0.2, duration: 1.0}   # in-hand rotation by 0.2 rad
final_palm_goal: {x_p: 0.2, y_p: 0.35, th_p: 0.3}
belief: {A: 0.06, B: 0.03}           # believed half sides (the truth is A = 0.05, B = 0.035)
options:
  grip_depth: 0.01                   # lowered tip: h = -0.01
  gait_lift: 0.01                    # gait retraction from the face (step 2)
  standoff: 0.012                    # guarded approaches start this far in front of a face
  probe_depth: 0.01                  # an approach this far past the expected face is a miss
  scan_spacing: 0.008                # within the believed face (B = 0.03): 2 points
  scan_points: 2
  corner_probes: 10                  # bisection probes per corner
  probe_beyond: 0.015
  target_margin: 0.014               # relocation target this far past the estimated corner
  collision_margin: 0.005
  lift_margin: 0.01
  min_force_closure_margin: 0.05     # rad (2.9 deg)
  obstacle_strategy: around          # step 5: go around the corner first (or lift over)
  speed: 0.05
  palm_order: 2
  tolerance: 1.0e-9
refine:
  enabled: true
  intervals_per_segment: 1           # one shooting interval per plan segment (156 segments)
  max_step: 0.05                     # RK4 step; the carrier and the object twist are nonlinear
  effort_weight: 0.0                 # pure smallest correction of the plan
timing:
  mode: time_optimal                 # TOPPRA under the velocity/acceleration limits
