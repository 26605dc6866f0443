# Our own: a wall with three equivalent gaps, so the action density near the start has three modes.
name: three_gaps
description: >-
  Travel from around (-0.9, 0.0) to around (0.9, 0.0) through a wall across the plane that has
  three equally good gaps, at v = -0.7, 0.0 and 0.7.  The conflict near the start is in the y
  action and trimodal (right, straight, left).
plane: {origin: [0.48, 0.0, 0.55], scale: 0.2}
start: {center: [-0.9, 0.0], half_extent: [0.04, 0.12]}
goal: {center: [0.9, 0.0], radius: 0.08}
obstacles:
  # Wall pieces along v between the gaps [-0.98, -0.42], [-0.28, 0.28] and [0.42, 0.98].
  - {type: box, center: [0.0, -1.09], half_extent: [0.05, 0.11]}
  - {type: box, center: [0.0, -0.35], half_extent: [0.05, 0.07]}
  - {type: box, center: [0.0, 0.35], half_extent: [0.05, 0.07]}
  - {type: box, center: [0.0, 1.09], half_extent: [0.05, 0.11]}
routes:
  - {name: right, weight: 1.0, waypoints: [[-0.4, -0.7], [0.4, -0.7]]}
  - {name: middle, weight: 1.0, waypoints: [[-0.4, 0.0], [0.4, 0.0]]}
  - {name: left, weight: 1.0, waypoints: [[-0.4, 0.7], [0.4, 0.7]]}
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
