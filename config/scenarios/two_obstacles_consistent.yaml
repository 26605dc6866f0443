# Control: the two_obstacles layout with a consistent teacher (always left, then left).
name: two_obstacles_consistent
description: >-
  The two_obstacles layout, but every demonstration passes both boxes on the left: nothing to
  resolve.
plane: {origin: [0.48, 0.0, 0.55], scale: 0.2}
start: {center: [0.0, -0.9], half_extent: [0.15, 0.04]}
goal: {center: [0.0, 0.9], radius: 0.1}
obstacles:
  - {type: box, center: [0.0, -0.4], half_extent: [0.22, 0.12]}
  - {type: box, center: [0.0, 0.4], half_extent: [0.22, 0.12]}
routes:
  - {name: left_left, weight: 1.0,
     waypoints: [[-0.55, -0.62], [-0.55, -0.2], [0.0, 0.0], [-0.55, 0.2], [-0.55, 0.65]]}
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
