name: p
parameters: {l: 0.5}
states: [x, y, th]
inputs: [v, w]
dynamics:
  x: cos(th)*v
  th:   l*omega
