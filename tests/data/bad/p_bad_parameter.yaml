name: p
parameters:
  l: 0.5
  d: l/q
states: [x]
inputs: [v]
dynamics: {x: d*v}
