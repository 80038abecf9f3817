# Kinematic car (configs/kinematic_car.yaml) refined for effort with the steering angle bounded,
# |phi| <= 1.2 rad: without the bound the effort optimum steers towards phi = pi/2, where tan(phi)
# is infinite and turning costs no effort. The bound holds at every shooting node (phi' = u2, so
# phi is linear between nodes and the bound holds everywhere) and is checked densely on the
# independent re-simulation.
name: kinematic_car_bounded
problem: ../problems/kinematic_car.yaml
start: {x: 0, y: 0, phi: 0, th: 0}
waypoints:
  - {x: 0.5, y: 0.5, phi: 0, th: 0.3}
planner: {order: 3, tolerance: 1.0e-9, max_iterations: 20}
refine: {enabled: true, objective: effort}
constraints:
  state_bounds: {phi: [-1.2, 1.2]}
