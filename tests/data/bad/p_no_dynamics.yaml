name: p
states: [x]
inputs: [v]
