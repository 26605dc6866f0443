# Defaults of the ee_pose node (/lbr/joint_states -> /lbr/state/pose by forward kinematics).
# test/nodes/test_ee_pose.py checks that these equal the defaults the node declares.
ee_pose:
  ros__parameters:
    joint_names: [lbr_A1, lbr_A2, lbr_A3, lbr_A4, lbr_A5, lbr_A6, lbr_A7]
    warn_throttle_s: 5.0        # s between warnings about skipped joint states
