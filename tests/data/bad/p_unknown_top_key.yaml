name: p
states: [x]
inputs: [v]
dynamic:
  x: v
