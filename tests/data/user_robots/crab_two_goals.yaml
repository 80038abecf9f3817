# Two goals for the crab (tests/data/user_robots/crab.yaml); its LS plan drives u1 at 1.0.
name: crab_two_goals
problem: crab.yaml
start: {x: 0, y: 0, th: 0, p1: 0, p2: 0, h1: 0, h2: 0}
waypoints:
  - {x: 0.4, y: 0.3, th: 0.5}
  - {x: 0.1, y: 0.8, th: -0.3}
refine: {enabled: false}
