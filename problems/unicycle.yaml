# The unicycle (kinematic wheel).
#   x' = cos(th) v,  y' = sin(th) v,  th' = w
# g1 = (cos th, sin th, 0), g2 = (0, 0, 1), [g1, g2] = (sin th, -cos th, 0): not nilpotent.
name: unicycle
description: Unicycle (not nilpotent; LS iterates)
states: [x, y, th]
inputs: [v, w]
dynamics:
  x: cos(th)*v
  y: sin(th)*v
  th: w
