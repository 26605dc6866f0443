# Our own, in 3-D: a low box between start and goal, passed over it or around it.
# Points are [u, v, w]: w is the height above the plane, on the scale of u and v.
name: over_or_around
description: >-
  Travel at the plane's height from the start region around (0.9, 0.0) to the goal around
  (-0.8, 0.0) past a low box (4 cm high).  The teacher either lifts over the box (w up to 8 cm,
  then down again) or goes around it at the plane's height on the -v side, half the time each,
  so near the start the demonstrations conflict in vz against vy and agree in vx.
plane: {origin: [0.48, 0.0, 0.55], scale: 0.2}
start: {center: [0.9, 0.0, 0.0], half_extent: [0.04, 0.15, 0.0]}
goal: {center: [-0.8, 0.0, 0.0], radius: 0.1}
obstacles:
  - {type: box, center: [0.1, 0.0], half_extent: [0.2, 0.3], height: 0.2}
routes:
  # Both first legs run at about 45 degrees: |vx| is alike, and |vz| (over) or |vy| (around).
  # At w = 0.4 (z = 0.63 m) the whole box of the scenario stays in reach tool-down.
  - {name: over, weight: 0.5, waypoints: [[0.45, 0.0, 0.4], [-0.35, 0.0, 0.4]]}
  - {name: around, weight: 0.5, waypoints: [[0.45, -0.5, 0.0], [-0.35, -0.5, 0.0]]}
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
