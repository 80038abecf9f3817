# Comparison on the kinematic car: 50 seeded goals within 0.3 of (0.5, 0.3, 0, 0.2).
# The steering is kept within +-1.2 rad in every NLP (state_bounds): without a bound the effort
# optimum drives phi through pi/2, where tan(phi) is infinite and turning costs no effort (IPOPT
# then ran 500 iterations without converging from every start on goal 1).
name: kinematic_car
problem: ../../problems/kinematic_car.yaml
start: {x: 0, y: 0, phi: 0, th: 0}
waypoints:
  - {x: 0.5, y: 0.3, phi: 0, th: 0.2}
planner: {order: 3, tolerance: 1.0e-9, max_iterations: 20}
refine: {intervals_per_segment: 4}
compare: {goals: 50, seed: 2, radius: 0.3, initial_distance: 0.3, objective: effort, peer: flatsys_car, peer_duration: 5.0, state_bounds: {phi: 1.2}}
