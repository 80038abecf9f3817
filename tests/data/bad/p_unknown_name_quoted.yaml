name: p
states: [x, th]
inputs: [v, w]
dynamics: {x: "cos(theta)*v", th: w}
