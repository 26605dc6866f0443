"""Command safety shared by the relay and the policy node: clamp, watchdog, policy controller."""

import numpy as np
import pytest

from umanip_ros.core.errors import ConfigError
from umanip_ros.core.robot.control import clamp_twist, PolicyController, Watchdog

MS = 1_000_000


# ------------------------------------------------------------------------------------------------
# Clamp and watchdog


def test_clamp_keeps_direction_and_limits_each_part():
    v = clamp_twist([0.3, 0.4, 0.0, 0.0, 0.0, 2.0], max_linear=0.1, max_angular=0.5)
    np.testing.assert_allclose(v, [0.06, 0.08, 0.0, 0.0, 0.0, 0.5])
    slow = [0.01, -0.02, 0.0, 0.05, 0.0, 0.0]
    np.testing.assert_array_equal(clamp_twist(slow, 0.1, 0.1), slow)


def test_watchdog_is_stale_before_any_input_after_the_timeout_and_on_a_clock_jump_back():
    dog = Watchdog(0.1)
    assert not dog.fresh(0)
    dog.feed(1000 * MS)
    assert dog.fresh(1000 * MS) and dog.fresh(1100 * MS)
    assert not dog.fresh(1101 * MS)
    assert not dog.fresh(999 * MS)   # the clock went back: stale until the next input
    with pytest.raises(ConfigError, match='timeout'):
        Watchdog(0.0)


# ------------------------------------------------------------------------------------------------
# The policy node's logic


class _Fixed:
    """A stand-in policy: action = gain * state, names as the pipeline saves them."""

    state_names_ = ('x', 'y')
    action_names_ = ('vx', 'vy')
    n_features_in_, n_actions_ = 2, 2

    def __init__(self, gain=1.0):
        self.gain = gain

    def predict(self, state):
        return self.gain * np.asarray(state)


def test_policy_controller_maps_names_clamps_and_zeroes_when_stale_or_bad():
    ctl = PolicyController(_Fixed(gain=1.0), max_linear=0.1, max_angular=0.1,
                           pose_timeout_s=0.1)
    assert ctl.command(0)[1] == 'no pose'
    assert ctl.pose(0, [0.03, -0.04, 0.3, 1, 0, 0, 0]) is None
    twist, status = ctl.command(50 * MS)
    np.testing.assert_allclose(twist, [0.03, -0.04, 0, 0, 0, 0])
    assert status == 'ok'
    ctl.pose(60 * MS, [0.6, 0.8, 0.3, 1, 0, 0, 0])
    twist, status = ctl.command(70 * MS)
    np.testing.assert_allclose(twist, [0.06, 0.08, 0, 0, 0, 0])
    assert status == 'clamped'
    twist, status = ctl.command(161 * MS)
    assert status == 'stale' and not twist.any()
    assert 'finite' in ctl.pose(200 * MS, [float('nan'), 0, 0.3, 1, 0, 0, 0])
    assert ctl.command(200 * MS)[1] == 'no pose'
    assert 'frame_id' in ctl.pose(300 * MS, [0, 0, 0.3, 1, 0, 0, 0], frame_id='world')


def test_policy_controller_reads_other_state_and_action_names():
    class Yz(_Fixed):
        state_names_ = ('y', 'z')
        action_names_ = ('vz', 'wz')

    ctl = PolicyController(Yz(0.1), 1.0, 1.0, 0.1)
    ctl.pose(0, [9.0, 0.2, 0.3, 1, 0, 0, 0])
    np.testing.assert_allclose(ctl.command(0)[0], [0, 0, 0.02, 0, 0, 0.03])

    class Nameless(_Fixed):
        state_names_ = action_names_ = None
        n_features_in_ = 3

    with pytest.raises(ConfigError, match='state_names'):
        PolicyController(Nameless(), 1.0, 1.0, 0.1)

    class Unknown(_Fixed):
        action_names_ = ('vx', 'speed')

    with pytest.raises(ConfigError, match='action_names'):
        PolicyController(Unknown(), 1.0, 1.0, 0.1)
