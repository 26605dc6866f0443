# Parameters of the policy node (ros2 run umanip_ros policy --ros-args --params-file ...).
# These are the defaults the node declares (a test checks); see docs/nodes_io.md.
policy:
  ros__parameters:
    model_path: ''        # saved policy folder (config.json + weights.safetensors); required
    rate_hz: 100.0        # command rate (Hz)
    max_linear: 0.1       # largest linear speed of the command (norm), m/s
    max_angular: 0.1      # largest angular speed of the command (norm), rad/s
    pose_timeout: 0.1     # a pose older than this (s) gives a zero command
    enabled: true         # command the robot from start-up; ~/enable (SetBool) changes it
