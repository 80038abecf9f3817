# Chained form with 4 states (MATH.md section 4).
#   x1' = u1, x2' = u2, x3' = x2 u1, x4' = x3 u1
# g1 = (1, 0, x2, x3), g2 = (0, 1, 0, 0): nilpotent of step 3, and [g2, [g1, g2]] = 0 (not free).
name: chained4
description: Chained form, 4 states (step 3 nilpotent)
states: [x1, x2, x3, x4]
inputs: [u1, u2]
dynamics:
  x1: u1
  x2: u2
  x3: x2*u1
  x4: x3*u1
