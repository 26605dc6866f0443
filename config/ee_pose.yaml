# Defaults of the ee_pose node (/<robot_name>/joint_states -> /<robot_name>/state/pose).
# test/nodes/test_ee_pose.py checks that these equal the defaults the node declares.
ee_pose:
  ros__parameters:
    robot_name: lbr             # the driver's robot_name: topic prefix, frames <robot_name>_link_*
    tool_offset: [0.0, 0.0, 0.0]  # tool centre point in <robot_name>_link_ee (m); 0: the flange
    warn_throttle_s: 5.0        # s between warnings about skipped joint states
    # joint_names: [lbr_A1, lbr_A2, lbr_A3, lbr_A4, lbr_A5, lbr_A6, lbr_A7]  # unset: robot_name_A*
