name: p
states: [x, th]
inputs: [v, w]
dynamics:
  x: cos(th)*v + 1
  th: w
