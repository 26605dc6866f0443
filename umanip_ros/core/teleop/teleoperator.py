"""A scripted person demonstrating with a space mouse: buttons, steering, letting go.

:class:`Operator` strings the pieces together the way the paper's operator worked: press the start
button (:data:`spacenav.BUTTON_START`), wait a moment, push the puck towards the route's waypoints
and the goal -- the steering is :class:`.teacher.ScriptedTeacher`'s, the device and driver are
:class:`.spacenav.SpaceMouse` -- let go in the goal, and press the stop button; a demonstration
that has not arrived after ``timeout_s`` is discarded with both buttons.  It is a clocked state
machine with no ROS in it: the ``scripted_teacher`` node calls :meth:`Operator.poll` with its clock
and the measured end-effector position and publishes what it returns.
"""

from dataclasses import dataclass

import numpy as np

from umanip_ros.core.teleop import spacenav
from umanip_ros.core import checks
from umanip_ros.core.errors import UmanipError

STATE_IDLE = 'idle'          # no demonstration planned
STATE_READY = 'ready'        # planned (begin), waiting for go: the arm is being put at the start
STATE_STARTING = 'starting'  # start button pressed, about to move
STATE_MOVING = 'moving'      # steering with the puck
STATE_STOPPING = 'stopping'  # let go; about to press stop (or discard)
STATE_DONE = 'done'          # reached the goal, stop pressed
STATE_FAILED = 'failed'      # timed out, discarded
FINISHED = (STATE_DONE, STATE_FAILED)


@dataclass(frozen=True)
class Output:
    """One publication of the space-mouse driver.

    ``twist`` (6,) is the ``/spacenav/twist`` message, or None for a buttons-only ``Joy``;
    ``axes`` (6,) and ``buttons`` (list of int) are the ``/spacenav/joy`` message sent with it.
    """

    time: float
    twist: np.ndarray
    axes: np.ndarray
    buttons: list


class Operator:
    """The scripted teacher's hand on a space mouse, one demonstration at a time.

    Parameters
    ----------
    teacher : ScriptedTeacher
        Plans each demonstration (route, start) and steers it.
    mouse : SpaceMouse
    button_hold_s : float
        How long a button stays down.
    reaction_s : float
        Pause between pressing start and moving, and between letting go and pressing stop.
    timeout_s : float
        A demonstration still moving after this long (s) is discarded.
    """

    def __init__(self, teacher, mouse, button_hold_s=0.15, reaction_s=0.3, timeout_s=40.0):
        for name, value in (('button_hold_s', button_hold_s), ('reaction_s', reaction_s),
                            ('timeout_s', timeout_s)):
            checks.positive(value, name)
        if reaction_s <= mouse.static_period:
            checks.fail('reaction_s', f"more than the space mouse's static period "
                                      f'({mouse.static_period} s)', reaction_s)
        self.teacher = teacher
        self.mouse = mouse
        self.button_hold_s = float(button_hold_s)
        self.reaction_s = float(reaction_s)
        self.timeout_s = float(timeout_s)
        self.state = STATE_IDLE
        self.index = None
        self.route = None
        self.start_xy = None
        self._presses = []
        self._move_at = None
        self._moving_since = None
        self._last_command = None
        self._finish_state = None

    def begin(self, index, start=None):
        """Plan demonstration ``index``: returns ``(start_xy, route)``; the state is 'ready'.

        ``start`` forces the start point (m), e.g. where the arm is when no simulator can put
        it at the planned one.
        """
        if self.state not in (STATE_IDLE, *FINISHED):
            raise UmanipError(f'Operator.begin: demonstration {self.index} is {self.state}')
        self.start_xy, self.route = self.teacher.begin(index, start=start)
        self.index = int(index)
        self.state = STATE_READY
        return self.start_xy.copy(), self.route

    def go(self, t):
        """Press the start button at time ``t`` (s); moving follows ``reaction_s`` later."""
        if self.state != STATE_READY:
            raise UmanipError(f'Operator.go: expected a planned demonstration, state is '
                              f'{self.state}')
        self.state = STATE_STARTING
        self._press(t, spacenav.GESTURE_START)
        self._move_at = t + self.button_hold_s + self.reaction_s

    def _press(self, t, gesture):
        self._presses = [(t, spacenav.gesture_buttons(gesture)),
                         (t + self.button_hold_s, [0] * spacenav.N_BUTTONS)]

    def _due_presses(self, t):
        out = []
        while self._presses and self._presses[0][0] <= t:
            _, buttons = self._presses.pop(0)
            out.append(Output(time=t, twist=None, axes=self.mouse.axes.copy(), buttons=buttons))
        return out

    def _finish(self, t, gesture, state):
        self.state = STATE_STOPPING
        self._press(t + self.reaction_s, gesture)
        self._finish_state = state

    def poll(self, t, xy):
        """What the driver publishes at time ``t`` (s) with the flange at ``xy`` (m).

        ``xy`` may be None while no position is known (the hand then stays off the puck).
        Returns a list of :class:`Output`, often empty.
        """
        t = float(t)
        out = []
        if self.state == STATE_STARTING:
            out += self._due_presses(t)
            if t >= self._move_at:
                self.state = STATE_MOVING
                self._moving_since = t
                self._last_command = None
        if self.state == STATE_MOVING:
            velocity = None
            if xy is not None:
                dt = None if self._last_command is None else max(t - self._last_command, 0.0)
                velocity = self.teacher.command(xy, dt)
                self._last_command = t
            if self.teacher.done:
                self._finish(t, spacenav.GESTURE_STOP, STATE_DONE)
            elif t - self._moving_since > self.timeout_s:
                self._finish(t, spacenav.GESTURE_DISCARD, STATE_FAILED)
            else:
                event = self.mouse.poll(t, velocity)
                if event is not None:
                    out.append(Output(time=t, twist=event.twist, axes=event.axes,
                                      buttons=[0] * spacenav.N_BUTTONS))
        if self.state == STATE_STOPPING:
            event = self.mouse.poll(t, None)
            if event is not None:
                out.append(Output(time=t, twist=event.twist, axes=event.axes,
                                  buttons=[0] * spacenav.N_BUTTONS))
            out += self._due_presses(t)
            if not self._presses:
                self.state = self._finish_state
        return out
