# Kinematic car with rear-axle reference point (MATH.md section 4), wheelbase l.
#   x' = cos(th) u1,  y' = sin(th) u1,  phi' = u2,  th' = tan(phi)/l u1
# Not nilpotent in these coordinates; z = (x, tan(phi)/(l cos^3 th), tan th, y) makes it chained.
name: kinematic_car
description: Kinematic car (steering angle phi, heading th)
parameters: {l: 1.0}
# Actuator limits (timing and the minimum-time refinement): speed u1 (m/s, m/s^2) and steering
# rate u2 (rad/s, rad/s^2).
limits:
  velocity: {u1: 0.5, u2: 1.0}
  acceleration: {u1: 1.0, u2: 2.0}
states: [x, y, phi, th]
inputs: [u1, u2]
dynamics:
  x: cos(th)*u1
  y: sin(th)*u1
  phi: u2
  th: tan(phi)/l*u1
