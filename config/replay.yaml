# Parameters of the replay node (ros2 run umanip_ros replay --ros-args --params-file ...).
# These are the defaults the node declares (a test checks); see docs/nodes_io.md.
replay:
  ros__parameters:
    bag_path: ''          # the bag directory to play; required
    # topics: [/lbr/command/twist]   # topics to play; unset (the default): every topic
    rate: 1.0             # speed factor: 2.0 plays twice as fast
    loop: false           # start again after the last message, until stopped
    start_delay: 1.0      # s between start-up and the first message (for discovery)
    relay_node: /teleop_relay   # takes the arm from this relay while commands play; '' for none
