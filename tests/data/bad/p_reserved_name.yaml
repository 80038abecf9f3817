name: p
states: [x, sin]
inputs: [v]
dynamics: {x: v}
