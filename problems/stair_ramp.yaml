# Two fingers over a ramp up, a plateau and a ramp down (issue 15: slopes); RELOCATION.md model A, side view.
# Palm (body) at horizontal position b and height c; finger i has its tip at (b + s_i, z_i).
# Free kinematics (every finger in the air): b' = u_b, c' = u_c, s_i' = w_i, z_i' = v_i.
# In contact a tip is fixed in the world (no slip): b' + s_i' = 0, z_i' = 0, so on S_12^{ab}
#   b' = u_b, s_1' = s_2' = -u_b, c' = u_c (the same on a slope: the tip is fixed).
# Surfaces 1-5 (ground, ramp up, plateau, ramp down, far ground) and the material below each are
# derived from the profile (stratopt.manipulation.model.terrain_from_profile); the ramps rise
# H over a run of L (slope H / L = 0.2 <= max_slope 0.3) and meet their neighbours without a riser.
name: stair_ramp
description: Two fingers over a ramp up, a plateau and a ramp down (a terrain profile)
parameters:
  H: 0.10        # ramp rise
  L: 0.50        # ramp run
  x_r: 1.0       # foot of the ramp up
  plateau: 0.60  # length of the plateau
  s_min: -0.6    # reach limits of a finger along the body
  s_max: 0.6
  l_min: 0.12    # length limits c - z_i
  l_max: 0.5
  gap: 0.15      # fingers never cross: s_1 < s_2 - gap
limits:          # actuator limits for timing (stratopt.timing): |u| <= velocity, |du/dt| <= acceleration
  velocity: {u_b: 0.5, u_c: 0.3, w1: 0.8, v1: 0.5, w2: 0.8, v2: 0.5}
  acceleration: {u_b: 2.0, u_c: 2.0, w1: 4.0, v1: 4.0, w2: 4.0, v2: 4.0}
states: [b, c, s1, z1, s2, z2]
inputs: [u_b, u_c, w1, v1, w2, v2]
dynamics:
  b: u_b
  c: u_c
  s1: w1
  z1: v1
  s2: w2
  z2: v2
manipulation:
  palm: [b, c]
  palm_roles: {travel: b, height: c}
  manipulation_variables: [s1, z1, s2, z2]
  min_contacts: 1
  fingers:
    "1": {tip: {X: b + s1, Z: z1}, inputs: [w1, v1]}
    "2": {tip: {X: b + s2, Z: z2}, inputs: [w2, v2]}
  terrain:       # a piecewise-linear profile: ground, ramp up, plateau, ramp down, ground
    profile: [[0, 0], [x_r, 0], [x_r + L, H], [x_r + L + plateau, H], [x_r + 2*L + plateau, 0], [x_r + 2*L + plateau + 2, 0]]
    labels: [ground, ramp up, plateau, ramp down, far ground]
  limits:
    reach_1_min: {expr: s1 - s_min, kind: reach}
    reach_1_max: {expr: s_max - s1, kind: reach}
    reach_2_min: {expr: s2 - s_min, kind: reach}
    reach_2_max: {expr: s_max - s2, kind: reach}
    length_1_min: {expr: c - z1 - l_min, kind: length}
    length_1_max: {expr: l_max - (c - z1), kind: length}
    length_2_min: {expr: c - z2 - l_min, kind: length}
    length_2_max: {expr: l_max - (c - z2), kind: length}
    no_crossing: {expr: s2 - s1 - gap, kind: collision}
