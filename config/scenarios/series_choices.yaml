# Our own benchmark layout: two successive two-way choices (rejoining between them), every
# combination.
name: series_choices
description: >-
  From (-0.9, 0) to (0.9, 0) past two boxes in a row; each is passed above or below, and the
  routes meet in the gap between them, so the four combinations give two successive conflicts.
plane: {origin: [0.48, 0.0, 0.55], scale: 0.2}
start: {center: [-0.9, 0.0], half_extent: [0.04, 0.12]}
goal: {center: [0.9, 0.0], radius: 0.08}
obstacles:
  - {type: box, center: [-0.4, 0.0], half_extent: [0.1, 0.22]}
  - {type: box, center: [0.35, 0.0], half_extent: [0.1, 0.22]}
routes:
  - {name: up_up, weight: 0.25,
     waypoints: [[-0.55, 0.45], [-0.25, 0.45], [-0.02, 0.0], [0.2, 0.45], [0.5, 0.45]]}
  - {name: up_down, weight: 0.25,
     waypoints: [[-0.55, 0.45], [-0.25, 0.45], [-0.02, 0.0], [0.2, -0.45], [0.5, -0.45]]}
  - {name: down_up, weight: 0.25,
     waypoints: [[-0.55, -0.45], [-0.25, -0.45], [-0.02, 0.0], [0.2, 0.45], [0.5, 0.45]]}
  - {name: down_down, weight: 0.25,
     waypoints: [[-0.55, -0.45], [-0.25, -0.45], [-0.02, 0.0], [0.2, -0.45], [0.5, -0.45]]}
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
