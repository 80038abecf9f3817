name: p
states: [x, y]
inputs: [v, w]
dynamics:
  x: v
  x: w
