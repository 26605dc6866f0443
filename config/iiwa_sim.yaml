# Defaults of the iiwa_sim node (the pybullet iiwa 7 behind the FRI driver's twist interface).
# test/nodes/test_iiwa_sim.py checks that these equal the defaults the node declares.
iiwa_sim:
  ros__parameters:
    scenario: one_obstacle      # name under config/scenarios/ or a path to a scenario file
    rate_hz: 100.0              # control and /lbr/joint_states rate (Hz), like the FRI driver
    max_linear: 0.1             # commanded linear speed limit (m/s)
    max_angular: 0.1            # commanded angular speed limit (rad/s)
    command_timeout: 0.2        # s without a command until the twist is zeroed
    # start_xy: [0.66, 0.0]     # flange (x, y) in lbr_link_0 (m); unset: start region centre
    reset_random: false         # ~/reset draws the start from the scenario's start region
    seed: 0                     # seed of those draws
    real_time_factor: 1.0       # with publish_clock: sim time / wall time; <= 0 as fast as possible
    publish_clock: false        # step in a thread and publish /clock (others use_sim_time)
    contact_period: 1.0         # s of sim time between repeated /lbr/sim/contact reports
