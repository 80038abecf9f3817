# Chained form with 5 states.
#   x1' = u1, x2' = u2, x3' = x2 u1, x4' = x3 u1, x5' = x4 u1
# g1 = (1, 0, x2, x3, x4), g2 = (0, 1, 0, 0, 0): nilpotent of step 4.
name: chained5
description: Chained form, 5 states (step 4 nilpotent)
states: [x1, x2, x3, x4, x5]
inputs: [u1, u2]
dynamics:
  x1: u1
  x2: u2
  x3: x2*u1
  x4: x3*u1
  x5: x4*u1
