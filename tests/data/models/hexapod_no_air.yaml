# The hexapod without the stratum where both tripods are in the air: along S12 ⊂ S1 the closures
# reach rank 6 of 7 (lifting tripod 1, d/dh1, is never available), so Theorem 1 fails.
name: hexapod_no_air
parameters: {l: 0.5}
states: [x, y, th, phi1, phi2, h1, h2]
inputs: [u1, u2, u3, u4]
contacts: {c1: h1, c2: h2}
strata:
  S12:
    contacts: [c1, c2]
    dynamics: {x: cos(th)*(u1 + u2), y: sin(th)*(u1 + u2), th: l*u1 - l*u2, phi1: u1, phi2: u2}
  S1:
    contacts: [c1]
    dynamics: {x: cos(th)*u1, y: sin(th)*u1, th: l*u1, phi1: u1, phi2: u2, h2: u4}
