name: p
states: [x, y
inputs: [v]
dynamics: {x: v}
