# A car that cannot turn: x' = u1, y' = 0.5 u1. The bracket distribution has rank 1 of 2.
name: not_controllable
states: [x, y]
inputs: [u1]
dynamics:
  x: u1
  y: 0.5*u1
