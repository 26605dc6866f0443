# Our own benchmark layout: one wide box, passed far out on either side (long detours, shallow
# split).
name: wide_box
description: >-
  From (0.9, 0) to (-0.8, 0) past a box that spans most of the plane's width; the teacher goes
  around it on the left or on the right.
plane: {origin: [0.48, 0.0, 0.55], scale: 0.2}
start: {center: [0.9, 0.0], half_extent: [0.04, 0.15]}
goal: {center: [-0.8, 0.0], radius: 0.1}
obstacles:
  - {type: box, center: [0.15, 0.0], half_extent: [0.15, 0.6]}
routes:
  - {name: left, weight: 0.5,
     waypoints: [[0.4, 0.82], [-0.1, 0.82]]}
  - {name: right, weight: 0.5,
     waypoints: [[0.4, -0.82], [-0.1, -0.82]]}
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
