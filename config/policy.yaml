# Parameters of the policy node (ros2 run umanip_ros policy --ros-args --params-file ...).
# These are the defaults the node declares (a test checks); see docs/nodes_io.md.
policy:
  ros__parameters:
    model_path: ''        # saved policy folder (config.json + weights.safetensors); required
    rate_hz: 100.0        # command rate (Hz)
    max_linear: 0.1       # largest linear speed of the command (norm), m/s
    max_angular: 0.1      # largest angular speed of the command (norm), rad/s
    pose_timeout: 0.1     # a pose older than this (s) gives a zero command
    enabled: false        # command from start-up; else ~/enable (SetBool) switches it on
    relay_node: /teleop_relay   # takes the arm from this relay while enabled; '' for none
    twist_in_tip_frame: true    # must equal the driver's inv_jac_ctrl.twist_in_tip_frame
    tool_orientation: [0.0, 1.0, 0.0, 0.0]   # held tool orientation (x y z w): tool down
    hold_gain: 5.0        # 1/s at which the plane and the tool orientation are held
    # plane_z: 0.55       # height (m) of the plane held; unset: the first pose's height
