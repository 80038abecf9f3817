name: p
states: [x]
inputs: [v]
dynamics:
  x: __import__("os").system("true")
