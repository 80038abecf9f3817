# Stair-climbing demo (issue 6 a) refined by CasADi and retimed time-optimally (issue 6, item 5):
# the same run as configs/stair_climb.yaml plus the refine: and timing: sections that ordinary runs
# use (stratopt.manipulation.postprocess). The limits are the problem's `limits:` section.
# stratopt solve configs/stair_climb_refined.yaml   (writes results/stair_climb_refined/)
name: stair_climb_refined
problem: ../problems/stair_climb.yaml
start: {b: 0.35, c: 0.40, s1: -0.25, z1: 0.0, s2: 0.25, z2: 0.0}
goal: {"1": "2", "2": "2"}        # final bottom stratum S_12^22: both fingers on the stair
direction: 1                      # the fingers travel towards +X
relocation_order: ["2", "1"]      # the leading finger first
options:
  clearance: 0.05                 # margin above an obstacle when overstepping it (dotted line, Fig. 6)
  gait_lift: 0.04                 # lift height of a finger gait on its own surface
  edge_margin: 0.08               # contacts are placed at least this far from an estimated edge
  reach_margin: 0.05              # distance kept from the reach limits
  leg_margin: 0.02                # distance kept from the length limits
  nominal_leg: 0.40               # body height above the lowest contact chosen by step 1
  scan_spacing: 0.15              # distance between scan points (step 2)
  scan_points: 3                  # scan points per finger and iteration
  max_loops: 4                    # step 4 loop limit
  palm_order: 2                   # P. Hall order of the palm planner (step 1)
refine:
  enabled: true
  intervals_per_segment: 2        # two shooting intervals per plan segment
  max_step: 0.05                  # model A's stratum fields are constant, so RK4 is exact at any step
  effort_weight: 0.0              # pure smallest correction: the intervals of a segment keep one
                                  # direction, so the timing runs them as one line (no stop)
timing:
  mode: time_optimal              # TOPPRA under the problem's velocity/acceleration limits
