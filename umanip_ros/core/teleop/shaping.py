"""Shaping space-mouse input into the teacher's command, and holding the latest one.

``/spacenav/twist`` carries the space mouse driver's output: the puck's deflection normalised to
its ``full_scale`` times the driver's ``linear_scale`` / ``angular_scale``, both 1.0 by default,
so full deflection is +-1.0.  :class:`CommandShaper` sets each input component below
``dead_band`` to zero, drops the axes not listed in ``axes`` (by default the planar task's vx,
vy), multiplies the linear part by its ``linear_scale`` and the angular part by its
``angular_scale`` (by default 0.1: full deflection is the largest speed, 0.1 m/s and
0.1 rad/s) and clamps the result to ``max_linear`` / ``max_angular``
(:func:`umanip_ros.core.robot.control.clamp_twist`): the teacher's command, in the base frame.
:class:`CommandHold` keeps the latest shaped command and gives zero once the input is older
than ``input_timeout``.
"""

import numpy as np

from umanip_ros.core import checks
from umanip_ros.core.data.cdr import finite_floats
from umanip_ros.core.data.schema import DEFAULT_ACTION, field_columns, TWIST_FIELDS
from umanip_ros.core.robot.control import clamp_floats, Watchdog, ZERO_TWIST


class CommandShaper:
    """Space-mouse twist in, robot twist command out.

    Parameters
    ----------
    linear_scale : float
        Linear command (m/s) per unit of linear input.
    angular_scale : float
        Angular command (rad/s) per unit of angular input.
    dead_band : float
        Input components with a magnitude below this (input units) are zero: a hand resting on
        the puck never holds it exactly at zero.
    max_linear, max_angular : float
        Speed limits (norms), m/s and rad/s.
    axes : sequence of str
        The twist fields (``TWIST_FIELDS``) passed on; the others are always zero: by default
        ``('vx', 'vy')``, the paper's motions in the table plane.
    """

    def __init__(self, linear_scale=0.1, angular_scale=0.1, dead_band=0.005, max_linear=0.1,
                 max_angular=0.1, axes=DEFAULT_ACTION):
        self.linear_scale = checks.positive(linear_scale, 'linear_scale')
        self.angular_scale = checks.positive(angular_scale, 'angular_scale')
        self.dead_band = checks.non_negative(dead_band, 'dead_band')
        self.max_linear = checks.positive(max_linear, 'max_linear')
        self.max_angular = checks.positive(max_angular, 'max_angular')
        self.axes, columns = field_columns(axes, TWIST_FIELDS, 'axes')
        gain = np.zeros(6)
        gain[:3], gain[3:] = self.linear_scale, self.angular_scale
        mask = np.zeros(6, dtype=bool)
        mask[columns] = True
        self._gains = np.where(mask, gain, 0.0).tolist()

    def shape(self, twist6):
        """The command (6,) ndarray for one input twist ``(vx, vy, vz, wx, wy, wz)``.

        Raises
        ------
        DataError
            The input is not six finite numbers.
        """
        return np.array(self.shape_floats(twist6))

    def shape_floats(self, twist6):
        """:meth:`shape` as a list of six floats: the relay's path, up to a thousand inputs a
        second, where building arrays would cost more than the arithmetic."""
        u = finite_floats(twist6, 6, 'twist')
        band = self.dead_band
        shaped = [0.0 if abs(x) < band else x * gain for x, gain in zip(u, self._gains)]
        return clamp_floats(shaped, self.max_linear, self.max_angular)


class CommandHold:
    """The latest command and its age: zero once the input is older than ``timeout_s``."""

    def __init__(self, timeout_s):
        self.watchdog = Watchdog(checks.positive(timeout_s, 'input_timeout'))
        self._command = ZERO_TWIST.copy()

    def update(self, t_ns, command):
        """A new command, received at ``t_ns``."""
        self._command = command
        self.watchdog.feed(t_ns)

    def clear(self):
        """Zero from now on, until the next :meth:`update` (a bad input was received)."""
        self._command = ZERO_TWIST.copy()
        self.watchdog.reset()

    def current(self, now_ns):
        """``(command, fresh)`` at ``now_ns``: the latest command, or zeros if it is stale."""
        if self.watchdog.fresh(now_ns):
            return self._command, True
        return ZERO_TWIST, False
