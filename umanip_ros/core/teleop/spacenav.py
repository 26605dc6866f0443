"""The space mouse as its ROS driver presents it: motion events, axes, buttons, and gestures.

The paper's operator demonstrated with a 3Dconnexion space mouse.  Its ROS 2 driver
(joystick_drivers/spacenav) does not publish at a fixed rate: it publishes ``/spacenav/twist``
and ``/spacenav/joy`` on each device event, the axes being the device's integer counts divided
by ``full_scale`` (512) and, for the twist, multiplied by ``linear_scale`` / ``angular_scale``;
once no event has come for a static period (30 polls of 1 ms) it publishes zeros (the driver
repeats them every static period while idle).  The buttons in ``Joy.buttons`` are the held state
of each button.  :class:`SpaceMouse` emulates device and driver for a scripted hand: a jittered
event process while the puck is deflected, noisy integer counts saturating at ``max_counts``,
and one zero message a static period after the last event, then silence (a relay must zero a
stale input itself either way).  :class:`ButtonGestures` is the one definition of how the
buttons start, stop and discard a demonstration (see :data:`BUTTON_START`); the scripted teacher
presses them and the teleoperation relay decodes them with it.
"""

from dataclasses import dataclass

import numpy as np

from umanip_ros.core import checks
from umanip_ros.core.errors import ConfigError

# Which button does what.  A gesture lasts from the first button going down until all are up
# again, and the set of buttons held during it decides: BUTTON_START alone starts a
# demonstration, BUTTON_STOP alone stops (keeps) it, both discard it.  Deciding on release makes
# "both" robust to one finger landing a little before the other.
BUTTON_START = 0
BUTTON_STOP = 1
N_BUTTONS = 2
N_AXES = 6

GESTURE_START = 'start'
GESTURE_STOP = 'stop'
GESTURE_DISCARD = 'discard'
GESTURES = (GESTURE_START, GESTURE_STOP, GESTURE_DISCARD)

# The driver's defaults: counts are divided by FULL_SCALE, full deflection of the puck, so that
# it reads +-1.0 there (with the driver's linear_scale and angular_scale of 1.0).
FULL_SCALE = 512.0
MAX_COUNTS = 512
LINEAR_SCALE = 1.0
ANGULAR_SCALE = 1.0
# m/s at the robot per unit of /spacenav/twist: the relay's linear_scale, which makes full
# deflection its largest speed.
COMMAND_SCALE = 0.1
# 30 polls of the driver's 1 ms timer without an event, then it zeroes the output.
STATIC_PERIOD_S = 0.03


def gesture_buttons(gesture):
    """The ``Joy.buttons`` state (length :data:`N_BUTTONS`) held to make ``gesture``."""
    held = {GESTURE_START: (BUTTON_START,), GESTURE_STOP: (BUTTON_STOP,),
            GESTURE_DISCARD: (BUTTON_START, BUTTON_STOP)}
    if gesture not in held:
        raise ConfigError(f'gesture: expected one of {list(GESTURES)}, got {gesture!r}')
    return [1 if i in held[gesture] else 0 for i in range(N_BUTTONS)]


class ButtonGestures:
    """Decodes successive ``Joy.buttons`` states into demonstration gestures.

    Feed every ``/spacenav/joy`` message's buttons to :meth:`update`; it returns
    :data:`GESTURE_START`, :data:`GESTURE_STOP` or :data:`GESTURE_DISCARD` on the message that
    releases the last held button, and None otherwise.  An empty ``buttons`` list carries no
    button information (older drivers send one with motion events) and is ignored.  Buttons
    other than :data:`BUTTON_START` and :data:`BUTTON_STOP` take no part.
    """

    def __init__(self):
        self._pressed = set()

    def update(self, buttons):
        """The gesture completed by this buttons state, or None."""
        if len(buttons) == 0:
            return None
        held = {i for i, b in enumerate(buttons) if b and i in (BUTTON_START, BUTTON_STOP)}
        self._pressed |= held
        if held or not self._pressed:
            return None
        pressed, self._pressed = self._pressed, set()
        if pressed == {BUTTON_START, BUTTON_STOP}:
            return GESTURE_DISCARD
        return GESTURE_START if BUTTON_START in pressed else GESTURE_STOP


@dataclass(frozen=True)
class SpaceMouseEvent:
    """One driver publication: ``/spacenav/twist`` and the ``/spacenav/joy`` axes with it.

    ``axes`` (6,) are the normalised counts (vx vy vz wx wy wz order, as in ``Joy.axes``);
    ``twist`` (6,) is what ``/spacenav/twist`` carries (m/s, rad/s with the scales below).
    """

    time: float
    axes: np.ndarray
    twist: np.ndarray

    @property
    def is_zero(self):
        return not np.any(self.axes)


class SpaceMouse:
    """A space mouse and its driver, moved by a scripted hand.

    Parameters
    ----------
    linear_scale : float
        The driver's ``linear_scale``: ``/spacenav/twist`` linear = normalised axis * this
        (the driver's default, 1.0).
    angular_scale : float
        The driver's ``angular_scale``.
    command_scale : float
        What the hand knows of the relay: m/s at the robot per unit of ``/spacenav/twist``
        linear (the relay's ``linear_scale``), so it pushes as far as a velocity needs.
    full_scale : float
        Counts per normalised unit (the driver's ``full_scale``).
    max_counts : int
        Where the puck saturates, in counts.
    event_rate_hz : float
        Mean rate of device events while the puck is deflected.
    event_jitter : float
        Event intervals are ``(1 + event_jitter * U(-1, 1)) / event_rate_hz``; in [0, 1).
    noise_counts : float
        Standard deviation (counts) of the hand's and sensor's noise on each deflected axis.
    static_period : float
        s without an event after which the driver publishes zero (once).  Keep it longer than
        the longest event interval, or the output drops to zero while moving.
    seed : int or numpy.random.Generator
    """

    def __init__(self, linear_scale=LINEAR_SCALE, angular_scale=ANGULAR_SCALE,
                 command_scale=COMMAND_SCALE, full_scale=FULL_SCALE, max_counts=MAX_COUNTS,
                 event_rate_hz=50.0, event_jitter=0.4, noise_counts=3.0,
                 static_period=STATIC_PERIOD_S, seed=0):
        for name, value in (('linear_scale', linear_scale), ('angular_scale', angular_scale),
                            ('command_scale', command_scale), ('full_scale', full_scale),
                            ('max_counts', max_counts),
                            ('event_rate_hz', event_rate_hz), ('static_period', static_period)):
            checks.positive(value, name)
        if not 0.0 <= checks.number(event_jitter, 'event_jitter') < 1.0:
            checks.fail('event_jitter', 'a number in [0, 1)', event_jitter)
        checks.non_negative(noise_counts, 'noise_counts')
        longest = (1.0 + event_jitter) / event_rate_hz
        if longest >= static_period:
            checks.fail('static_period', f'more than the longest event interval (1 + '
                        f'event_jitter) / event_rate_hz = {longest:.4f} s, or the output would '
                        'drop to zero mid-motion', static_period)
        self.linear_scale = float(linear_scale)
        self.angular_scale = float(angular_scale)
        self.command_scale = float(command_scale)
        self.full_scale = float(full_scale)
        self.max_counts = int(max_counts)
        self.event_rate_hz = float(event_rate_hz)
        self.event_jitter = float(event_jitter)
        self.noise_counts = float(noise_counts)
        self.static_period = float(static_period)
        self._rng = np.random.default_rng(seed)
        self._next_event = None
        self._last_event = None
        self._zeroed = True
        self.axes = np.zeros(N_AXES)

    @property
    def max_speed(self):
        """The largest linear speed (m/s) at the robot on one axis: the puck at ``max_counts``."""
        return self.max_counts / self.full_scale * self.linear_scale * self.command_scale

    def counts(self, velocity):
        """The counts (6,) the hand holds for a planar ``velocity`` (vx, vy) in m/s at the robot,
        noise-free."""
        v = np.asarray(velocity, dtype=np.float64).reshape(2)
        c = np.zeros(N_AXES)
        c[:2] = v / (self.linear_scale * self.command_scale) * self.full_scale
        return c

    def _event(self, t, counts):
        counts = np.clip(np.rint(counts), -self.max_counts, self.max_counts)
        self.axes = counts / self.full_scale
        scale = np.repeat([self.linear_scale, self.angular_scale], 3)
        return SpaceMouseEvent(time=float(t), axes=self.axes.copy(), twist=self.axes * scale)

    def poll(self, t, velocity=None):
        """The driver's output at time ``t`` (s): a :class:`SpaceMouseEvent` or None.

        ``velocity`` is the planar velocity (vx, vy) in m/s the hand pushes for; None or zero
        means the hand is off the puck.  Poll often (a few times per event interval); each
        call produces at most one event.
        """
        t = float(t)
        deflected = velocity is not None and np.any(np.asarray(velocity) != 0.0)
        if deflected:
            if self._next_event is None:
                self._next_event = t
            if t >= self._next_event:
                counts = self.counts(velocity)
                counts[:2] += self.noise_counts * self._rng.standard_normal(2)
                jitter = 1.0 + self.event_jitter * self._rng.uniform(-1.0, 1.0)
                self._next_event = t + jitter / self.event_rate_hz
                self._last_event = t
                self._zeroed = False
                return self._event(t, counts)
        else:
            self._next_event = None
        if not self._zeroed and t - self._last_event > self.static_period:
            self._zeroed = True
            return self._event(t, np.zeros(N_AXES))
        return None
