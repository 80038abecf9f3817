# Unicycle parallel parking (configs/unicycle.yaml: one metre sideways at the same heading) with a
# circular pole of radius 0.3 at (0, 0.5), on the straight line from the start to the goal. The LS
# plan (the warm start) drives through it; the effort refinement goes round it: the pole is a path
# constraint g(x) >= 0 at every shooting node, and the independent re-simulation is checked
# against it at 50 samples per segment (a violation would exit with code 5).
name: unicycle_obstacle
problem: ../problems/unicycle.yaml
start: {x: 0, y: 0, th: 0}
waypoints:
  - {x: 0, y: 1, th: 0}
planner: {order: 3, tolerance: 1.0e-9, max_iterations: 20}
refine: {enabled: true, objective: effort}
constraints:
  path:
    - {name: pole, expr: "(x - 0)**2 + (y - 0.5)**2 - 0.3**2"}
