# The paper's Scenario 1 (Section IV-A, Figures 3-7): one box between start and goal.
# Geometry in normalised plane units (about [-1, 1]); teacher and evaluation in SI units.
name: one_obstacle
description: >-
  Travel from the start region around (0.9, 0.0) to the goal around (-0.8, 0.0) past one box.
  The teacher passes it on the left or on the right, so the demonstrations conflict in the y
  action near the start: about (-0.6, -0.6) against (-0.6, +0.6) in normalised action units.
plane: {origin: [0.48, 0.0, 0.55], scale: 0.2}
start: {center: [0.9, 0.0], half_extent: [0.04, 0.15]}
goal: {center: [-0.8, 0.0], radius: 0.1}
obstacles:
  - {type: box, center: [0.28, 0.0], half_extent: [0.12, 0.25]}
routes:
  # The first leg runs at 45 degrees, so vx and vy have the same size near the start.
  - {name: left, weight: 0.5, waypoints: [[0.4, 0.5], [-0.1, 0.5]]}
  - {name: right, weight: 0.5, waypoints: [[0.4, -0.5], [-0.1, -0.5]]}
teacher:
  speed: 0.05
  noise: 0.15
  noise_correlation_s: 0.5
  rate_hz: 100.0
  waypoint_tolerance: 0.01
  route_choice: quota
  seed: 0
demonstrations: 10
evaluation:
  trials: 20
  timeout_s: 40.0
  max_speed: 0.1
  clearance: 0.015
  stall_window_s: 5.0
  seed: 1
