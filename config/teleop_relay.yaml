# Parameters of the teleop relay (ros2 run umanip_ros teleop_relay --ros-args --params-file ...).
# These are the defaults the node declares (a test checks); see docs/nodes_io.md.
teleop_relay:
  ros__parameters:
    rate_hz: 100.0          # republish rate of /lbr/command/twist (Hz)
    input_timeout: 0.1      # s without /spacenav/twist until the command is zero
    linear_scale: 1.0       # m/s of command per unit of /spacenav/twist linear
    angular_scale: 1.0      # rad/s of command per unit of /spacenav/twist angular
    dead_band: 0.005        # input components below this count as zero (input units)
    max_linear: 0.1         # largest linear speed of the command (norm), m/s
    max_angular: 0.1        # largest angular speed of the command (norm), rad/s
    axes: [vx, vy, vz, wx, wy, wz]   # twist fields passed on; e.g. [vx, vy] for the table plane
    output_dir: umanip_demos   # sessions go to <output_dir>/<session>/demo_NNN
    session: ''             # empty: session_<YYYYmmdd_HHMMSS>
    storage: mcap           # or sqlite3
