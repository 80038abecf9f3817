# A two-legged walker seen from above (the stratopt tutorial, docs/tutorial.md).
# The body is at (x, y) with heading th; leg i swings by the angle a_i (input s_i) and is lifted to
# the height h_i (input v_i). A leg on the ground (h_i = 0) that swings pushes the body forward by
# r per radian and turns it about the other leg (half track w); a leg in the air swings freely.
name: tutorial_walker
description: Two-legged walker, legs lifted one at a time (stratopt tutorial)
parameters:
  r: 0.2         # stride per radian of leg swing
  w: 0.1         # half the distance between the legs
limits:
  velocity: {s1: 1.0, s2: 1.0, v1: 0.2, v2: 0.2}
  acceleration: {s1: 4.0, s2: 4.0, v1: 1.0, v2: 1.0}
states: [x, y, th, a1, a2, h1, h2]
inputs: [s1, s2, v1, v2]
contacts:
  c1: {level: h1, label: "leg 1 on the ground"}
  c2: {level: h2, label: "leg 2 on the ground"}
strata:
  S12:
    description: both legs on the ground
    contacts: [c1, c2]
    dynamics:
      x: r*cos(th)*(s1 + s2)
      y: r*sin(th)*(s1 + s2)
      th: r/w*(s2 - s1)
      a1: s1
      a2: s2
  S1:
    description: leg 1 on the ground, leg 2 in the air
    contacts: [c1]
    dynamics:
      x: r*cos(th)*s1
      y: r*sin(th)*s1
      th: -r/w*s1
      a1: s1
      a2: s2
      h2: v2
  S2:
    description: leg 2 on the ground, leg 1 in the air
    contacts: [c2]
    dynamics:
      x: r*cos(th)*s2
      y: r*sin(th)*s2
      th: r/w*s2
      a1: s1
      a2: s2
      h1: v1
  S0:
    description: both legs in the air
    contacts: []
    dynamics:
      a1: s1
      a2: s2
      h1: v1
      h2: v2
