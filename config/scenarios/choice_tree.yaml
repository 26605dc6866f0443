# Our own benchmark layout: a second two-way choice on each branch of the first (the branches
# never meet before the goal), every combination demonstrated.
name: choice_tree
description: >-
  From (-0.9, 0) to (0.9, 0): a box splits the way into an upper and a lower branch, and a disc
  on each branch splits it again, so there are four routes and three conflict regions.
plane: {origin: [0.48, 0.0, 0.55], scale: 0.2}
start: {center: [-0.9, 0.0], half_extent: [0.04, 0.12]}
goal: {center: [0.9, 0.0], radius: 0.08}
obstacles:
  - {type: box, center: [-0.35, 0.0], half_extent: [0.1, 0.25]}
  - {type: circle, center: [0.25, 0.55], radius: 0.12}
  - {type: circle, center: [0.25, -0.55], radius: 0.12}
routes:
  - {name: up_over, weight: 0.25,
     waypoints: [[-0.55, 0.5], [-0.15, 0.55], [0.1, 0.85], [0.4, 0.85]]}
  - {name: up_under, weight: 0.25,
     waypoints: [[-0.55, 0.5], [-0.15, 0.55], [0.1, 0.28], [0.4, 0.28]]}
  - {name: down_over, weight: 0.25,
     waypoints: [[-0.55, -0.5], [-0.15, -0.55], [0.1, -0.28], [0.4, -0.28]]}
  - {name: down_under, weight: 0.25,
     waypoints: [[-0.55, -0.5], [-0.15, -0.55], [0.1, -0.85], [0.4, -0.85]]}
teacher:
  speed: 0.05
  noise: 0.15
  noise_correlation_s: 0.5
  rate_hz: 100.0
  waypoint_tolerance: 0.01
  route_choice: quota
  seed: 0
demonstrations: 8
evaluation:
  trials: 20
  timeout_s: 40.0
  max_speed: 0.1
  clearance: 0.015
  stall_window_s: 5.0
  seed: 1
