# Ramps (issue 15: slopes): both fingers start on the ground, climb the ramp up, cross the
# plateau and go down the ramp to the far ground, standing on each slope on the way.
# stratopt solve configs/stair_ramp.yaml   (writes results/stair_ramp/)
name: stair_ramp
problem: ../problems/stair_ramp.yaml
start: {b: 0.35, c: 0.40, s1: -0.25, z1: 0.0, s2: 0.25, z2: 0.0}
goal: {"1": "5", "2": "5"}        # final bottom stratum S_12^55: both fingers on the far ground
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
  max_loops: 16                   # step 4 loop limit (one relocation per loop, plus the scans)
  palm_order: 2                   # P. Hall order of the palm planner (step 1)
  max_slope: 0.3                  # steepest slope stood on (the friction coefficient assumed)
