# Hexapod with two tripod leg groups (MATH.md section 6; the paper's section 4).
# State q = (x, y, th, phi1, phi2, h1, h2): body position and heading, the swing angles and the
# heights of the two leg groups; l is the moment arm of a group about the body's centre.
# With alpha = 1 when group 1 is on the ground (h1 = 0) and beta likewise for group 2:
#   x' = cos(th) (alpha u1 + beta u2),  y' = sin(th) (alpha u1 + beta u2)
#   th' = l alpha u1 - l beta u2,  phi1' = u1,  phi2' = u2,  h1' = u3,  h2' = u4
# f1 = (cos th, sin th, l, 1, 0, 0, 0), f2 = (cos th, sin th, -l, 0, 1, 0, 0).
# Each stratum below writes these equations with alpha and beta fixed; heights can change only in
# the strata where that group is in the air (the lift fields are the moving-off fields).
name: hexapod
description: Hexapod robot, two tripod leg groups (Bikfalvi et al.)
parameters: {l: 0.5}
# Actuator limits (used by timing modes time_optimal, duration, and checked in prescribed):
# leg swing rates u1, u2 in rad/s and rad/s^2, lift rates u3, u4 in m/s and m/s^2.
limits:
  velocity: {u1: 1.0, u2: 1.0, u3: 0.5, u4: 0.5}
  acceleration: {u1: 4.0, u2: 4.0, u3: 2.0, u4: 2.0}
states: [x, y, th, phi1, phi2, h1, h2]
inputs: [u1, u2, u3, u4]
contacts:
  c1: {level: h1, label: "tripod 1 on the ground"}
  c2: {level: h2, label: "tripod 2 on the ground"}
strata:
  S12:
    description: both tripods on the ground
    contacts: [c1, c2]
    dynamics:
      x: cos(th)*(u1 + u2)
      y: sin(th)*(u1 + u2)
      th: l*u1 - l*u2
      phi1: u1
      phi2: u2
  S1:
    description: tripod 1 on the ground, tripod 2 in the air
    contacts: [c1]
    dynamics:
      x: cos(th)*u1
      y: sin(th)*u1
      th: l*u1
      phi1: u1
      phi2: u2
      h2: u4
  S2:
    description: tripod 2 on the ground, tripod 1 in the air
    contacts: [c2]
    dynamics:
      x: cos(th)*u2
      y: sin(th)*u2
      th: -l*u2
      phi1: u1
      phi2: u2
      h1: u3
  S0:
    description: both tripods in the air
    contacts: []
    dynamics:
      phi1: u1
      phi2: u2
      h1: u3
      h2: u4
# How to draw the robot from above (animation.gif, `stratopt animate`): body polygon and leg
# attachment points in the body frame (x forward, y left), pose from the states. A tripod's legs are
# drawn on the ground where its contact holds and lifted (dashed) elsewhere; each leg swings with
# its group's angle (on the ground, the body advances as the legs sweep back).
drawing:
  pose: {x: x, y: y, heading: th}
  body: [[0.32, 0.1], [0.2, 0.16], [-0.2, 0.16], [-0.32, 0.1], [-0.32, -0.1], [-0.2, -0.16], [0.2, -0.16], [0.32, -0.1]]
  leg_groups:
    - name: tripod 1
      contact: c1
      length: 0.22
      color: tab:blue
      legs:
        - {attach: [0.25, 0.13], angle: pi/3 + phi1}        # front left
        - {attach: [0.0, -0.16], angle: -pi/2 - phi1}       # middle right
        - {attach: [-0.25, 0.13], angle: 2*pi/3 + phi1}     # rear left
    - name: tripod 2
      contact: c2
      length: 0.22
      color: tab:orange
      legs:
        - {attach: [0.25, -0.13], angle: -pi/3 - phi2}      # front right
        - {attach: [0.0, 0.16], angle: pi/2 + phi2}         # middle left
        - {attach: [-0.25, -0.13], angle: -2*pi/3 - phi2}   # rear right
