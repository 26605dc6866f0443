# Parameters of the teleop relay (ros2 run umanip_ros teleop_relay --ros-args --params-file ...).
# These are the defaults the node declares (a test checks); see docs/nodes_io.md.
teleop_relay:
  ros__parameters:
    rate_hz: 100.0          # republish rate of /lbr/command/twist (Hz)
    input_timeout: 0.1      # s without /spacenav/twist until the command is zero
    pose_timeout: 0.1       # s without /lbr/state/pose until the command is zero
    linear_scale: 0.1       # m/s per unit of /spacenav/twist linear: full deflection = 0.1 m/s
    angular_scale: 0.1      # rad/s per unit of /spacenav/twist angular
    dead_band: 0.005        # input components below this count as zero (input units)
    max_linear: 0.1         # largest linear speed of the command (norm), m/s
    max_angular: 0.1        # largest angular speed of the command (norm), rad/s
    axes: [vx, vy]          # twist fields the teacher commands; the others are held (plane, tool)
    output_dir: umanip_demos   # sessions go to <output_dir>/<session>/demo_NNN
    session: ''             # empty: session_<YYYYmmdd_HHMMSS>
    storage: mcap           # or sqlite3
    command_owner: ''       # who drives the arm: '' the relay; set by the policy node or a replay
    twist_in_tip_frame: true   # must equal the driver's inv_jac_ctrl.twist_in_tip_frame
    tool_orientation: [0.0, 1.0, 0.0, 0.0]   # held tool orientation (x y z w): tool down
    hold_gain: 5.0          # 1/s at which the plane and the tool orientation are held
    # plane_z: 0.55         # height (m) of the plane held; unset: the first pose's height
