name: p
states: [x, h]
inputs: [v, w]
contacts:
  c1: h
strata:
  S1:
    contacts: [c1]
    dynamics: {x: v}
  S0:
    contacts: [c2]
    dynamics: {x: v, h: w}
