# Defaults of the scripted_teacher node (a scripted person with a space mouse).
# test/nodes/test_scripted_teacher.py checks that these equal the defaults the node declares.
scripted_teacher:
  ros__parameters:
    scenario: one_obstacle      # name under config/scenarios/ or a path to a scenario file
    seed: -1                    # route and noise seed; -1: the scenario's teacher.seed
    demonstrations: 0           # per block of the route plan and for autostart; 0: the scenario's
    autostart: false            # run the demonstrations back to back from start-up
    first_index: 0              # index of the first demonstration
    sim_node: /iiwa_sim         # its start_xy + reset put the arm at the start; "" for none
    poll_rate_hz: 100.0         # how often the emulated driver polls the device (Hz)
    linear_scale: 1.0           # driver linear_scale: twist = counts / full_scale * this
    command_scale: 0.1          # m/s at the robot per unit of twist (the relay's linear_scale)
    full_scale: 512.0           # driver full_scale (counts per normalised axis)
    max_counts: 512             # where the puck saturates (counts): full deflection reads 1.0
    event_rate_hz: 50.0         # mean device event rate while the puck is pushed (Hz)
    event_jitter: 0.4           # relative jitter of the event intervals, in [0, 1)
    noise_counts: 3.0           # std of the axis noise (counts)
    static_period: 0.03         # s without events until the driver publishes zero (once)
    button_hold_s: 0.15         # how long a button stays down (s)
    reaction_s: 0.3             # s from a button to moving, and from letting go to a button
    timeout_s: 60.0             # a demonstration still moving after this (s) is discarded
    pause_s: 1.0                # s between demonstrations with autostart
    settle_tolerance: 0.005     # m from the planned start at which the reset counts as done
    settle_timeout: 5.0         # s to wait for the simulator / reset before starting anyway
    listen_timeout: 30.0        # s to wait for the relay to hear the twist and buttons, then start anyway
