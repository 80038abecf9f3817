# Hexapod walking in a tetrapod gait: three leg pairs (front, middle, rear), each a contact group.
# State (x, y, th, phi1, phi2, phi3, h1, h2, h3): body pose, the swing angle and the height of each
# pair. Pair i has moment arm a_i about the body centre (a1 = l, a2 = 0, a3 = -l). On the stratum
# where the pairs G are on the ground:
#   x' = cos(th) sum_{i in G} u_i,  y' = sin(th) sum_{i in G} u_i,  th' = sum_{i in G} a_i u_i,
#   phi_i' = u_i (every pair),  h_i' = w_i (pairs in the air only)
# f_i = (cos th, sin th, a_i, e_phi_i, 0): [f_i, f_j] = (a_i - a_j) (-sin th, cos th, 0, ...).
# All eight strata are declared, so Theorem 1 can use the chain S123 ⊂ S12 ⊂ S1 ⊂ S0; the gait
# synthesis keeps two pairs on the ground (it minimises contact changes).
name: tetrapod
description: Hexapod with three leg pairs (tetrapod gait), three contact groups
parameters: {l: 0.4}
states: [x, y, th, phi1, phi2, phi3, h1, h2, h3]
inputs: [u1, u2, u3, w1, w2, w3]
contacts:
  g1: {level: h1, label: "front pair on the ground"}
  g2: {level: h2, label: "middle pair on the ground"}
  g3: {level: h3, label: "rear pair on the ground"}
strata:
  S123:
    contacts: [g1, g2, g3]
    dynamics:
      x: cos(th)*(u1 + u2 + u3)
      y: sin(th)*(u1 + u2 + u3)
      th: l*u1 - l*u3
      phi1: u1
      phi2: u2
      phi3: u3
  S12:
    contacts: [g1, g2]
    dynamics:
      x: cos(th)*(u1 + u2)
      y: sin(th)*(u1 + u2)
      th: l*u1
      phi1: u1
      phi2: u2
      phi3: u3
      h3: w3
  S13:
    contacts: [g1, g3]
    dynamics:
      x: cos(th)*(u1 + u3)
      y: sin(th)*(u1 + u3)
      th: l*u1 - l*u3
      phi1: u1
      phi2: u2
      phi3: u3
      h2: w2
  S23:
    contacts: [g2, g3]
    dynamics:
      x: cos(th)*(u2 + u3)
      y: sin(th)*(u2 + u3)
      th: -l*u3
      phi1: u1
      phi2: u2
      phi3: u3
      h1: w1
  S1:
    contacts: [g1]
    dynamics:
      x: cos(th)*(u1)
      y: sin(th)*(u1)
      th: l*u1
      phi1: u1
      phi2: u2
      phi3: u3
      h2: w2
      h3: w3
  S2:
    contacts: [g2]
    dynamics:
      x: cos(th)*(u2)
      y: sin(th)*(u2)
      phi1: u1
      phi2: u2
      phi3: u3
      h1: w1
      h3: w3
  S3:
    contacts: [g3]
    dynamics:
      x: cos(th)*(u3)
      y: sin(th)*(u3)
      th: -l*u3
      phi1: u1
      phi2: u2
      phi3: u3
      h1: w1
      h2: w2
  S0:
    contacts: []
    dynamics:
      phi1: u1
      phi2: u2
      phi3: u3
      h1: w1
      h2: w2
      h3: w3
# How to draw the robot from above (animation.gif, `stratopt animate`): each leg pair is drawn on the
# ground where its contact holds and lifted (dashed) elsewhere, swinging with its pair's angle.
drawing:
  pose: {x: x, y: y, heading: th}
  body: [[0.45, 0.1], [0.35, 0.16], [-0.35, 0.16], [-0.45, 0.1], [-0.45, -0.1], [-0.35, -0.16], [0.35, -0.16], [0.45, -0.1]]
  leg_groups:
    - name: front pair
      contact: g1
      length: 0.22
      color: tab:blue
      legs:
        - {attach: [l, 0.14], angle: pi/3 + phi1}
        - {attach: [l, -0.14], angle: -pi/3 - phi1}
    - name: middle pair
      contact: g2
      length: 0.22
      color: tab:green
      legs:
        - {attach: [0, 0.16], angle: pi/2 + phi2}
        - {attach: [0, -0.16], angle: -pi/2 - phi2}
    - name: rear pair
      contact: g3
      length: 0.22
      color: tab:orange
      legs:
        - {attach: [-l, 0.14], angle: 2*pi/3 + phi3}
        - {attach: [-l, -0.14], angle: -2*pi/3 - phi3}
