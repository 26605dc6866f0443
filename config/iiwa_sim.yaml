# Defaults of the iiwa_sim node (the pybullet iiwa 7 behind the FRI driver's twist interface).
# They are the driver's behaviour; the last three are kinder than the driver, and off.
# test/nodes/test_iiwa_sim.py checks that these equal the defaults the node declares.
iiwa_sim:
  ros__parameters:
    scenario: one_obstacle      # name under config/scenarios/ or a path to a scenario file
    rate_hz: 100.0              # control and /lbr/joint_states rate (Hz), like the FRI driver
    twist_in_tip_frame: true    # the driver's: twists read in lbr_link_ee (false: lbr_link_0)
    damping: 0.2                # the driver's inv_jac_ctrl.damping of its pseudo-inverse
    command_timeout: 0.2        # s without a command until timeout_action
    timeout_action: zero        # zero joint velocity (current driver); stop: stop it (older)
    max_linear: 0.1             # linear speed limit (m/s), applied only with clamp
    max_angular: 0.1            # angular speed limit (rad/s), applied only with clamp
    reset_random: false         # ~/reset draws the start from the scenario's start region
    seed: 0                     # seed of those draws
    real_time_factor: 1.0       # with publish_clock: sim time / wall time; <= 0: unpaced
    publish_clock: false        # step in a thread and publish /clock (others use_sim_time)
    contact_period: 1.0         # s of sim time between repeated /lbr/sim/contact reports
    clamp: false                # kinder: clamp the twist to max_linear / max_angular
    hold_plane: false           # kinder: hold the height and the tool orientation itself
    posture_gain: 0.0           # kinder when > 0: pull the elbow to its rest posture (1/s)
    # start_xy: [0.66, 0.0]     # flange (x, y) in lbr_link_0 (m); unset: start region centre
