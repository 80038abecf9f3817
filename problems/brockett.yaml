# Brockett's nonholonomic integrator (MATH.md section 4).
#   x1' = u1,  x2' = u2,  x3' = x1 u2 - x2 u1
# g1 = (1, 0, -x2), g2 = (0, 1, x1), [g1, g2] = (0, 0, 2): nilpotent of step 2.
name: brockett
description: Brockett's nonholonomic integrator (step 2 nilpotent)
states: [x1, x2, x3]
inputs: [u1, u2]
dynamics:
  x1: u1
  x2: u2
  x3: x1*u2 - x2*u1
