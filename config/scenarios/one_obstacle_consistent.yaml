# Our own control experiment: Scenario 1's layout with a consistent teacher (one route only).
# There is nothing to resolve: the curator should find no conflict cluster and change nothing.
name: one_obstacle_consistent
description: >-
  The one_obstacle layout, but the teacher always passes the box on the left.  The
  demonstrations agree everywhere, so no conflict should be detected and the policy learned from
  the original data should already succeed.
plane: {origin: [0.48, 0.0, 0.55], scale: 0.2}
start: {center: [0.9, 0.0], half_extent: [0.04, 0.15]}
goal: {center: [-0.8, 0.0], radius: 0.1}
obstacles:
  - {type: box, center: [0.28, 0.0], half_extent: [0.12, 0.25]}
routes:
  - {name: left, weight: 1.0, waypoints: [[0.4, 0.5], [-0.1, 0.5]]}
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
