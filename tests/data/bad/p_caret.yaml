name: p
states: [x, y]
inputs: [v]
dynamics:
  x: v
  y: x^2*v
