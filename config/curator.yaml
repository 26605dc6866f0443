# Parameters of the curator node (ros2 run umanip_ros curator --ros-args --params-file ...).
# The curation defaults here equal CurationParams (core/curation/params.py); a test checks.
curator:
  ros__parameters:
    bag_path: ''          # bag or session folder to curate (inside data_root)
    output_dir: ''        # where curated bags, report, plots and policy go (inside data_root)
    data_root: ''         # paths outside it are refused
    command_topic: /lbr/command/twist   # Twist or TwistStamped commands in the bags
    pose_topic: /lbr/state/pose         # PoseStamped poses of lbr_link_ee in the bags
    joint_topic: /lbr/joint_states      # JointState: the poses by forward kinematics where a bag has none
    tau: 0.0              # uncertainty threshold; 0: adapt to the data (tau_factor x noise floor)
    tau_factor: 4.0       # an adapted tau is this many times the median uncertainty
    m: 6.0                # DBSCAN radius = m * eps
    r: 0.1                # radius of the kept action choice around a_s
    bandwidth: 0.15       # Gaussian KDE bandwidth
    min_samples: 3        # DBSCAN min points; smallest cluster / action choice
    variant: consistent   # or: paper (exactly Algorithm 1)
    max_passes: 4
    random_state: 0
    state_names: [x, y]
    action_names: [vx, vy]
    uncertainty_steps: 800
    policy_steps: 1000
