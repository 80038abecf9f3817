# The unicycle (kinematic wheel).
#   x' = cos(th) v,  y' = sin(th) v,  th' = w
# g1 = (cos th, sin th, 0), g2 = (0, 0, 1), [g1, g2] = (sin th, -cos th, 0): not nilpotent.
name: unicycle
description: Unicycle (not nilpotent; LS iterates)
# Actuator limits: forward speed v (m/s, m/s^2) and turn rate w (rad/s, rad/s^2).
limits:
  velocity: {v: 0.5, w: 1.0}
  acceleration: {v: 1.0, w: 2.0}
states: [x, y, th]
inputs: [v, w]
dynamics:
  x: cos(th)*v
  y: sin(th)*v
  th: w
