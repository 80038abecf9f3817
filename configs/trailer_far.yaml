# The trailer moved 1.5 sideways at the same headings: far beyond LS's critical distance, so the
# step-length rule cuts the way into many short LS steps.
name: trailer_far
problem: ../problems/trailer.yaml
start: {x: 0, y: 0, th0: 0, th1: 0}
waypoints:
  - {x: 0, y: 1.5, th0: 0, th1: 0}
planner: {order: 3, tolerance: 1.0e-9, max_iterations: 20}
