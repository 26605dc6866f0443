# Parameters of the coach node (ros2 run umanip_ros coach --ros-args -p session_dir:=...).
# These are the defaults the node declares (a test checks); the curation parameters are the
# curator's (config/curator.yaml), so that the coach's last report is the curator's decision.
coach:
  ros__parameters:
    session_dir: ''       # the folder the relay records into, <output_dir>/<session>; required
    scenario: ''          # scenario drawn under the pictures (name or YAML file); empty: none
    poll_period: 0.1      # s between two looks at the session folder
    min_cover: 3          # a start cell / route stretch covered by fewer demonstrations: a hint
    weak_share: 0.2       # a majority is weak if it leads by at most this share of votes (or 1)
    max_hints: 5          # coverage hints of each kind (start, route) at most
    confirm: true         # after a warm update, refit from scratch while no new bag waits
    pictures: true        # a picture per update in <session_dir>/coach/
    niceness: 10          # how much the worker thread lowers its priority
    tau: 0.0              # as the curator's
    tau_factor: 4.0
    m: 6.0
    r: 0.1
    bandwidth: 0.15
    min_samples: 3
    variant: consistent
    max_passes: 4
    random_state: 0
    state_names: [x, y]
    action_names: [vx, vy]
    uncertainty_steps: 800
