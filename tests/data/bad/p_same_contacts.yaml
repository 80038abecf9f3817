name: p
states: [x, h]
inputs: [v, w]
contacts: {c1: h}
strata:
  A: {contacts: [c1], dynamics: {x: v}}
  B: {contacts: [c1], dynamics: {x: w}}
  C: {contacts: [], dynamics: {x: v, h: w}}
