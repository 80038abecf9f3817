name: base
parameters: {l: 0.5}
states: [x, y, th]
inputs: [v, w]
dynamics:
  x: cos(th)*v
  y: sin(th)*v
  th: l*w
