# Step down (issue 15): both fingers start on the upper level and end on the lower level.
# stratopt solve configs/stair_down.yaml   (writes results/stair_down/)
name: stair_down
problem: ../problems/stair_down.yaml
start: {b: 0.35, c: 0.55, s1: -0.25, z1: 0.15, s2: 0.25, z2: 0.15}
goal: {"1": "2", "2": "2"}        # final bottom stratum S_12^22: both fingers on the lower level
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
  max_loops: 6                    # step 4 loop limit (one relocation per loop, plus the scans)
  palm_order: 2                   # P. Hall order of the palm planner (step 1)
