# Our own: one disc shifted off the straight line, passed below 70 % and above 30 % of the time.
# The resolver should keep the more frequent action choice (below).
name: uneven_split
description: >-
  Travel from around (-0.9, 0.0) to around (0.9, 0.0) past a disc that sits slightly above the
  straight line.  The teacher takes the short way below it in 70 % of the demonstrations and the
  long way above it in 30 %, so the conflict near the start has an uneven action density.
plane: {origin: [0.48, 0.0, 0.55], scale: 0.2}
start: {center: [-0.9, 0.0], half_extent: [0.04, 0.12]}
goal: {center: [0.9, 0.0], radius: 0.08}
obstacles:
  - {type: circle, center: [0.0, 0.15], radius: 0.3}
routes:
  - {name: below, weight: 0.7, waypoints: [[-0.4, -0.5], [0.4, -0.5]]}
  - {name: above, weight: 0.3, waypoints: [[-0.4, 0.85], [0.4, 0.85]]}
teacher:
  speed: 0.05
  noise: 0.15
  noise_correlation_s: 0.5
  rate_hz: 100.0
  waypoint_tolerance: 0.02
  route_choice: quota
  seed: 0
demonstrations: 10
evaluation:
  trials: 20
  timeout_s: 40.0
  max_speed: 0.1
  clearance: 0.03
  stall_window_s: 5.0
  seed: 1
