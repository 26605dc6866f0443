# The paper's Scenario 2 (Section IV-B, Figures 1, 8-11): two boxes on the line start -> goal.
# Geometry in normalised plane units (about [-1, 1]); teacher and evaluation in SI units.
name: two_obstacles
description: >-
  Travel from the start region around (0.0, -0.9) to the goal around (0.0, 0.9) past two boxes.
  Every route passes the first box on either side, meets the others between the boxes around
  (0.0, 0.0), and passes the second box on either side, so the demonstrations conflict in the x
  action twice: at the start and around (0.0, 0.0).
plane: {origin: [0.48, 0.0, 0.55], scale: 0.2}
start: {center: [0.0, -0.9], half_extent: [0.15, 0.04]}
goal: {center: [0.0, 0.9], radius: 0.1}
obstacles:
  - {type: box, center: [0.0, -0.4], half_extent: [0.22, 0.12]}
  - {type: box, center: [0.0, 0.4], half_extent: [0.22, 0.12]}
routes:
  - {name: left_left, weight: 0.25,
     waypoints: [[-0.55, -0.62], [-0.55, -0.2], [0.0, 0.0], [-0.55, 0.2], [-0.55, 0.65]]}
  - {name: left_right, weight: 0.25,
     waypoints: [[-0.55, -0.62], [-0.55, -0.2], [0.0, 0.0], [0.55, 0.2], [0.55, 0.65]]}
  - {name: right_left, weight: 0.25,
     waypoints: [[0.55, -0.62], [0.55, -0.2], [0.0, 0.0], [-0.55, 0.2], [-0.55, 0.65]]}
  - {name: right_right, weight: 0.25,
     waypoints: [[0.55, -0.62], [0.55, -0.2], [0.0, 0.0], [0.55, 0.2], [0.55, 0.65]]}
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
