name: p
states: [x, v]
inputs: [v]
dynamics: {x: v}
