name: p
states: [x]
inputs: [v]
strata:
  S0: {dynamics: {x: v}}
dynamics: {x: v}
