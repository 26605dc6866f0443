"""The relay's command shaping: dead band, axes, scale, clamp; the hold and its timeout."""

import math

import numpy as np
import pytest

from umanip_ros.core.errors import ConfigError, DataError
from umanip_ros.core.teleop.shaping import CommandHold, CommandShaper

MS = 1_000_000


# ------------------------------------------------------------------------------------------------
# Command shaping


def test_shaper_applies_dead_band_axes_scale_and_clamp_in_that_order():
    shaper = CommandShaper(linear_scale=2.0, angular_scale=0.5, dead_band=0.01, max_linear=0.1,
                           max_angular=1.0, axes=('vx', 'vy', 'wz'))
    out = shaper.shape([0.03, 0.005, 0.04, 0.2, 0.0, -0.4])
    # vy is in the dead band, vz and wx are not passed on, vx doubled, wz halved.
    np.testing.assert_allclose(out, [0.06, 0.0, 0.0, 0.0, 0.0, -0.2])
    fast = shaper.shape([0.3, 0.4, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(fast, [0.06, 0.08, 0.0, 0.0, 0.0, 0.0])
    assert math.isclose(np.linalg.norm(fast[:3]), 0.1)


def test_shaper_refuses_non_finite_input_and_bad_parameters_by_name():
    shaper = CommandShaper()
    with pytest.raises(DataError, match='finite'):
        shaper.shape([float('nan'), 0, 0, 0, 0, 0])
    for kwargs, name in (({'linear_scale': 0}, 'linear_scale'), ({'dead_band': -1}, 'dead_band'),
                         ({'max_angular': float('inf')}, 'max_angular'),
                         ({'axes': ['vx', 'vq']}, 'axes')):
        with pytest.raises(ConfigError, match=name):
            CommandShaper(**kwargs)


def test_hold_gives_the_latest_command_while_fresh_and_zero_after():
    hold = CommandHold(0.1)
    cmd = np.array([0.05, 0, 0, 0, 0, 0])
    assert not hold.current(0)[1]
    hold.update(10 * MS, cmd)
    np.testing.assert_array_equal(hold.current(60 * MS)[0], cmd)
    command, fresh = hold.current(111 * MS)
    assert not fresh and not command.any()
    hold.update(200 * MS, cmd)
    hold.clear()
    assert not hold.current(200 * MS)[0].any()
