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

from umanip_ros.core import checks
from umanip_ros.core.errors import UmanipError
from umanip_ros.core.teleop import spacenav
from umanip_ros.core.teleop.teacher import ScriptedTeacher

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


# The cycle's own states around the operator's: putting the arm at the start.
STATE_RESETTING = 'resetting'  # asking the simulator to put the arm at the planned start
STATE_SETTLING = 'settling'    # waiting for the pose to arrive there
#: The status is republished at least this often (s of the caller's clock) while it holds.
STATUS_PERIOD_S = 1.0
# The space mouse's noise has a random stream of its own, apart from the teacher's.
STREAM_MOUSE = 0x6D6F757365


class DemonstrationCycle:
    """The ``scripted_teacher`` node's logic: one :class:`Operator` demonstration after another.

    For each demonstration it plans the start and the route, has the arm put at the start when
    a simulator is there (the caller sends the requests when :meth:`poll` asks and reports back
    with :meth:`reset_done` / :meth:`reset_failed`), waits for the pose to arrive there, lets
    the operator demonstrate, and with ``autostart`` goes on after ``pause_s`` until
    ``demonstrations`` are done.  Times are integer ns of the caller's clock.

    Parameters
    ----------
    operator : Operator
    demonstrations : int
        How many demonstrations ``autostart`` runs (the size of the route plan's blocks).
    autostart : bool
    first_index : int
        Index of the first demonstration.
    simulator : str or None
        Name of the simulator node that resets the arm (for messages); None: there is none,
        each demonstration starts where the arm is.
    pause_s, settle_tolerance, settle_timeout : float
        s between demonstrations; m from the start at which the arm counts as there; s to wait
        for the simulator and the arm before starting anyway.
    listen_timeout : float
        s to wait, once the arm is at the start, for the space mouse's topics to reach a
        listener (:meth:`poll`'s ``heard``: the relay) before pressing start anyway, with a
        warning: a press that nobody hears records nothing.
    log : callable, optional
        ``log(level, line)``, level ``'info'`` or ``'warn'``.
    """

    def __init__(self, operator, demonstrations, autostart=False, first_index=0, simulator=None,
                 pause_s=1.0, settle_tolerance=0.005, settle_timeout=5.0, listen_timeout=30.0,
                 log=None):
        self.operator = operator
        self.demonstrations = checks.integer(demonstrations, 'demonstrations')
        self._next_index = checks.integer(first_index, 'first_index', low=0)
        self.simulator = simulator or None
        self.pause_s = checks.positive(pause_s, 'pause_s')
        self.settle_tolerance = checks.positive(settle_tolerance, 'settle_tolerance')
        self.settle_timeout = checks.positive(settle_timeout, 'settle_timeout')
        self.listen_timeout = checks.positive(listen_timeout, 'listen_timeout')
        self._settled_ns = None
        self._log = log or (lambda level, line: None)
        self.phase = STATE_IDLE
        self.completed = self.failed = 0
        self.remaining = self.demonstrations if autostart else 0
        self._since = self._reset_ns = self._next_start = None
        self._xy, self._pose_ns = None, -1
        self._await_start = self._reset_pending = False
        self._status, self._status_ns, self._changed = None, None, True

    # -- inputs --------------------------------------------------------------------------------
    def pose(self, t_ns, xy):
        """The measured flange position ``xy`` (m), stamped ``t_ns``."""
        self._xy, self._pose_ns = np.asarray(xy, dtype=np.float64)[:2], int(t_ns)

    @property
    def busy(self):
        """A demonstration is being prepared or made."""
        return self.phase not in (STATE_IDLE, *FINISHED)

    def start(self, now_ns):
        """Begin the next demonstration; returns ``(index, route)``.  Raises when busy."""
        if self.busy:
            raise UmanipError(f'demonstration {self.operator.index} is {self.phase}; wait for '
                              'it to finish')
        index = self._next_index
        self._next_index += 1
        start, route = self.operator.begin(index)
        self._log('info', f'demonstration {index}: route {route}, start '
                          f'{np.round(start, 4).tolist()}')
        self._await_start = self.simulator is not None
        self._reset_ns = self._settled_ns = None
        self._set_phase(STATE_RESETTING if self._await_start else STATE_SETTLING, now_ns)
        return index, route

    def reset_done(self, now_ns):
        """The simulator has put the arm at the start."""
        self._reset_pending = False
        self._reset_ns = int(now_ns)
        self._set_phase(STATE_SETTLING, now_ns)

    def reset_failed(self, why, now_ns):
        """The reset did not happen: the demonstration starts from where the arm is."""
        self._log('warn', f'{why}; starting from where the arm is')
        self._reset_pending = self._await_start = False
        self._set_phase(STATE_SETTLING, now_ns)

    # -- the cycle ---------------------------------------------------------------------------
    def poll(self, now_ns, reset_ready=False, heard=True):
        """Advance to ``now_ns``; ``reset_ready``: the simulator's services are there;
        ``heard``: the buttons and the twist reach a listener.

        Returns
        -------
        outputs : list of Output
            What the space mouse's driver publishes now.
        reset : bool
            Put the arm at ``operator.start_xy`` now (then report with :meth:`reset_done` or
            :meth:`reset_failed`).
        """
        reset = False
        if self.phase == STATE_RESETTING and not self._reset_pending:
            if reset_ready:
                self._reset_pending = reset = True
            elif self._elapsed(now_ns) > self.settle_timeout:
                self.reset_failed(f'no simulator at {self.simulator}', now_ns)
        if self.phase == STATE_SETTLING and self._settled(now_ns) and \
                self._heard(now_ns, heard):
            self.operator.go(now_ns * 1e-9)
        if not self.busy:
            self._autostart(now_ns)
        outputs = self.operator.poll(now_ns * 1e-9, self._xy)
        self._follow_operator(now_ns)
        return outputs, reset

    def status(self, now_ns):
        """The status to publish now (a dict), or None: on a change, else every
        :data:`STATUS_PERIOD_S`."""
        op = self.operator
        status = {'state': self.phase, 'index': op.index, 'route': op.route,
                  'start_xy': (None if op.start_xy is None
                               else [round(float(v), 5) for v in op.start_xy]),
                  'completed': self.completed, 'failed': self.failed,
                  'remaining': self.remaining, 'demonstrations': self.demonstrations}
        if not self._changed and status == self._status and \
                now_ns - self._status_ns < STATUS_PERIOD_S * 1e9:
            return None
        self._status, self._status_ns, self._changed = status, int(now_ns), False
        return status

    def _set_phase(self, phase, now_ns):
        self.phase, self._since, self._changed = phase, int(now_ns), True

    def _elapsed(self, now_ns):
        return (now_ns - self._since) * 1e-9

    def _settled(self, now_ns):
        if self._xy is None:
            return False
        start = self.operator.start_xy
        if not self._await_start or (self._pose_ns >= self._reset_ns and np.linalg.norm(
                self._xy - start) <= self.settle_tolerance):
            return True
        if self._elapsed(now_ns) > self.settle_timeout:
            self._log('warn', f'the arm is not at the start {np.round(start, 4).tolist()} after '
                              f'{self.settle_timeout} s; starting from '
                              f'{np.round(self._xy, 4).tolist()}')
            return True
        return False

    def _heard(self, now_ns, heard):
        """Whether to press start: somebody listens, or the wait for a listener is over."""
        if self._settled_ns is None:
            self._settled_ns = int(now_ns)
        if heard:
            return True
        waited = (now_ns - self._settled_ns) * 1e-9
        if waited > self.listen_timeout:
            self._log('warn', f'nobody has listened to the space mouse for {waited:.1f} s; '
                              f'starting demonstration {self.operator.index} anyway: it may '
                              'not be recorded')
            return True
        return False

    def _autostart(self, now_ns):
        if self.remaining <= 0 or self._xy is None:
            return
        if self._next_start is None:
            self._next_start = now_ns + (0 if self.phase == STATE_IDLE else self.pause_s * 1e9)
        if now_ns >= self._next_start:
            self._next_start = None
            self.remaining -= 1
            self.start(now_ns)

    def _follow_operator(self, now_ns):
        state = self.operator.state
        if state in (STATE_IDLE, STATE_READY) or state == self.phase:
            return
        if state == STATE_DONE:
            self.completed += 1
            self._log('info', f'demonstration {self.operator.index} done')
        elif state == STATE_FAILED:
            self.failed += 1
            self._log('warn', f'demonstration {self.operator.index} timed out; discarded')
        self._set_phase(state, now_ns)


def scripted_cycle(scenario, seed=None, demonstrations=None, mouse=None, hand=None, **cycle):
    """The scripted teacher's :class:`DemonstrationCycle` for ``scenario``.

    Its steering is a :class:`ScriptedTeacher` (``seed``, ``demonstrations`` per block of the
    route plan; None: the scenario's), its hand an :class:`Operator` (options ``hand``) on a
    :class:`spacenav.SpaceMouse` (options ``mouse``); ``cycle`` goes to the cycle.  The cycle
    steers on the flange's (x, y): a 3-D scenario is refused with a :class:`ConfigError`.
    """
    scenario.require_planar('the scripted teacher on a robot (scripted_teacher)')
    teacher = ScriptedTeacher(scenario, seed=seed, n_demonstrations=demonstrations)
    device = spacenav.SpaceMouse(seed=[teacher.seed, STREAM_MOUSE], **(mouse or {}))
    return DemonstrationCycle(Operator(teacher, device, **(hand or {})),
                              teacher.n_demonstrations, **cycle)
