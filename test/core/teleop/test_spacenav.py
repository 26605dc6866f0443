"""The space-mouse emulation (events, counts, zeroing) and the button gestures."""

import numpy as np
import pytest

from umanip_ros.core.errors import ConfigError
from umanip_ros.core.teleop import spacenav
from umanip_ros.core.teleop.spacenav import ButtonGestures, SpaceMouse


def run(mouse, velocity, seconds, poll=0.001, t0=0.0):
    """Poll ``mouse`` every ``poll`` s for ``seconds``; returns the events."""
    events = []
    for k in range(int(round(seconds / poll))):
        event = mouse.poll(t0 + k * poll, velocity)
        if event is not None:
            events.append(event)
    return events


def test_button_mapping_constants():
    assert (spacenav.BUTTON_START, spacenav.BUTTON_STOP) == (0, 1)
    assert spacenav.gesture_buttons('start') == [1, 0]
    assert spacenav.gesture_buttons('stop') == [0, 1]
    assert spacenav.gesture_buttons('discard') == [1, 1]
    with pytest.raises(ConfigError, match='gesture'):
        spacenav.gesture_buttons('pause')


@pytest.mark.parametrize('states, gestures', [
    ([[1, 0], [0, 0]], [None, 'start']),
    ([[0, 1], [0, 0]], [None, 'stop']),
    # Both, the second finger late and the first lifted early: one discard, on release.
    ([[1, 0], [1, 1], [0, 1], [0, 0]], [None, None, None, 'discard']),
    # Older drivers: buttons only as long as the highest event's index, empty with motion.
    ([[1], [], [0, 1], [0, 0]], [None, None, None, 'discard']),
    ([[0, 0], [], [0, 0]], [None, None, None]),
    # Other buttons take no part.
    ([[0, 0, 1], [0, 0, 0]], [None, None]),
    ([[1, 0], [0, 0], [0, 1], [0, 0]], [None, 'start', None, 'stop']),
])
def test_button_gestures_decide_on_release(states, gestures):
    decoder = ButtonGestures()
    assert [decoder.update(s) for s in states] == gestures


def test_events_come_at_the_jittered_rate_with_quantised_noisy_counts():
    mouse = SpaceMouse(event_rate_hz=50.0, event_jitter=0.4, noise_counts=3.0, seed=1)
    velocity = np.array([0.04, -0.03])
    events = run(mouse, velocity, 10.0)
    # 50 Hz, less a little for the 1 ms polling that an event waits for.
    assert 460 <= len(events) <= 510
    gaps = np.diff([e.time for e in events])
    assert gaps.min() >= 0.6 / 50 - 1e-9 and gaps.max() <= 1.4 / 50 + 0.001 + 1e-9
    assert gaps.std() > 0.002          # jittered, not a fixed rate
    axes = np.array([e.axes for e in events])
    counts = axes * mouse.full_scale
    assert np.allclose(counts, np.rint(counts))
    assert not np.any(axes[:, 2:])     # only the planar axes are pushed
    twists = np.array([e.twist for e in events])
    assert np.allclose(twists[:, :3], axes[:, :3] * mouse.linear_scale)
    # Unbiased: at the relay's scale (command_scale) the mean is the intended velocity at the
    # robot; the spread is the noise.
    assert np.allclose(twists[:, :2].mean(axis=0) * mouse.command_scale, velocity, atol=2e-4)
    noise = twists[:, :2].std(axis=0) / mouse.linear_scale * mouse.full_scale
    assert np.all((noise > 2.5) & (noise < 3.5))


def test_counts_saturate_at_full_deflection_which_reads_one_with_the_driver_defaults():
    mouse = SpaceMouse(noise_counts=0.0)
    (event,) = run(mouse, [1.0, -1.0], 0.001)
    assert np.array_equal(event.axes[:2] * mouse.full_scale, [512, -512])
    np.testing.assert_array_equal(event.twist[:2], [1.0, -1.0])
    # The relay's 0.1 m/s per unit makes full deflection its largest speed.
    assert mouse.max_speed == pytest.approx(0.1)
    small = SpaceMouse(noise_counts=0.0, max_counts=350, linear_scale=0.5)
    assert small.max_speed == pytest.approx(350 / 512 * 0.5 * 0.1)


def test_one_zero_a_static_period_after_letting_go_then_silence():
    mouse = SpaceMouse(static_period=0.03, seed=2)
    moving = run(mouse, [0.05, 0.0], 1.0)
    last = moving[-1].time
    released = run(mouse, None, 2.0, t0=1.0)
    assert len(released) == 1 and released[0].is_zero
    assert 0.03 < released[0].time - last <= 0.03 + 0.0011
    assert not np.any(released[0].twist)


def test_no_zero_while_moving_even_when_polled_coarsely():
    mouse = SpaceMouse(seed=3)
    events = run(mouse, [0.02, 0.02], 5.0, poll=0.01)
    assert not any(e.is_zero for e in events)
    assert len(events) > 100


def test_same_seed_same_events():
    a = run(SpaceMouse(seed=7), [0.03, 0.01], 1.0)
    b = run(SpaceMouse(seed=7), [0.03, 0.01], 1.0)
    c = run(SpaceMouse(seed=8), [0.03, 0.01], 1.0)
    assert [e.time for e in a] == [e.time for e in b]
    assert all(np.array_equal(x.axes, y.axes) for x, y in zip(a, b))
    assert [e.time for e in a] != [e.time for e in c]


@pytest.mark.parametrize('kwargs, name', [
    ({'static_period': 0.02}, 'static_period'),
    ({'event_jitter': 1.0}, 'event_jitter'),
    ({'event_rate_hz': 0.0}, 'event_rate_hz'),
    ({'noise_counts': -1.0}, 'noise_counts'),
    ({'linear_scale': float('nan')}, 'linear_scale'),
])
def test_bad_parameters_are_named(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        SpaceMouse(**kwargs)
