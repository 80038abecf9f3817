name: p
states: [x, h]
inputs: [v, w]
contacts: {c1: h}
strata:
  S1:
    contacts: [c1]
    dynamic: {x: v}
