# Our own: a wall with three equivalent gaps, so the action density near the start has three modes.
name: three_gaps
description: >-
  Travel from around (0.0, -0.9) to around (0.0, 0.9) through a wall across the plane that has
  three equally good gaps, at u = -0.7, 0.0 and 0.7.  The conflict near the start is in the x
  action and trimodal (left, straight, right).
plane: {origin: [0.48, 0.0, 0.55], scale: 0.2}
start: {center: [0.0, -0.9], half_extent: [0.12, 0.04]}
goal: {center: [0.0, 0.9], radius: 0.08}
obstacles:
  # Wall pieces between the gaps [-0.98, -0.42], [-0.28, 0.28] and [0.42, 0.98].
  - {type: box, center: [-1.09, 0.0], half_extent: [0.11, 0.05]}
  - {type: box, center: [-0.35, 0.0], half_extent: [0.07, 0.05]}
  - {type: box, center: [0.35, 0.0], half_extent: [0.07, 0.05]}
  - {type: box, center: [1.09, 0.0], half_extent: [0.11, 0.05]}
routes:
  - {name: left, weight: 1.0, waypoints: [[-0.7, -0.4], [-0.7, 0.4]]}
  - {name: middle, weight: 1.0, waypoints: [[0.0, -0.4], [0.0, 0.4]]}
  - {name: right, weight: 1.0, waypoints: [[0.7, -0.4], [0.7, 0.4]]}
teacher:
  speed: 0.05
  noise: 0.15
  noise_correlation_s: 0.5
  rate_hz: 100.0
  waypoint_tolerance: 0.02
  route_choice: quota
  seed: 0
demonstrations: 9
evaluation:
  trials: 20
  timeout_s: 40.0
  max_speed: 0.1
  clearance: 0.03
  stall_window_s: 5.0
  seed: 1
