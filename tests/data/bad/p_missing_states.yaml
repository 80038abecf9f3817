name: p
inputs: [v]
dynamics: {x: v}
