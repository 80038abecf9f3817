# A unicycle towing one trailer hitched at its axle (an Engel-type system: two inputs, four states,
# growth vector (2, 3, 4)).
#   x' = cos(th0) v,  y' = sin(th0) v,  th0' = w,  th1' = sin(th0 - th1) v / d
# (x, y) and th0: the tractor's axle position and heading; th1: the trailer's heading; d: the
# hitch-to-trailer-axle distance. g1 = (cos th0, sin th0, 0, sin(th0 - th1)/d), g2 = (0, 0, 1, 0);
# [g1, g2] = (sin th0, -cos th0, 0, -cos(th0 - th1)/d) and [g1, [g1, g2]] span the rest where
# th0 - th1 is away from +-pi/2: not nilpotent, so LS iterates and far goals need many steps.
name: trailer
description: Unicycle with one trailer (Engel type, not nilpotent)
parameters: {d: 0.5}
# Actuator limits: forward speed v (m/s, m/s^2) and turn rate w (rad/s, rad/s^2).
limits:
  velocity: {v: 0.5, w: 1.0}
  acceleration: {v: 1.0, w: 2.0}
states: [x, y, th0, th1]
inputs: [v, w]
dynamics:
  x: cos(th0)*v
  y: sin(th0)*v
  th0: w
  th1: sin(th0 - th1)*v/d
