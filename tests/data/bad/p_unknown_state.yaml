name: p
states: [x, y]
inputs: [v, w]
dynamics:
  x: v
  y: w
  z: v
