"""The teleop relay's logic: input in, command out at once and at a steady rate, all recorded.

Every space-mouse input is shaped (:class:`.shaping.CommandShaper`: the teacher's command, in the
base frame) and sent at once; a tick repeats the latest command for the robot's controller, which
expects a steady stream (unless an input went out since the last tick), and sends zero once the
input is stale (:class:`.shaping.CommandHold`) or after an input that is not finite.  What goes to
the driver is made by a :class:`~umanip_ros.core.robot.control.TaskCommand` from the teacher's
command and the latest pose: the plane and the tool orientation held, clamped, in the driver's
frame; zero without a fresh pose.  While a demonstration is recorded
(:class:`.recording.RecordingSession`), every teacher's command (base frame, whatever frame the
driver reads) and every valid pose go into its bag, so the data set does not depend on the driver's
setting; the space mouse's button gestures start, stop and discard demonstrations.  One source
drives the arm at a time: while :attr:`Relay.owner` names another (the policy node, a replay), the
relay sends and records nothing (:func:`check_owner`).  A lock keeps the input thread, the poses
and the ticks apart, so that the commands are sent, stamped and recorded in one order.
"""

import threading

from umanip_ros.core.data.schema import (
    COMMAND_TOPIC, DEFAULT_ACTION, DEFAULT_STORAGE, POSE_FRAME, POSE_TOPIC, SPACENAV_TWIST_TOPIC)
from umanip_ros.core.errors import ConfigError, DataError
from umanip_ros.core.robot.control import (
    check_pose, sender_options, TaskCommand, ZERO_FLOATS, ZERO_TWIST)
from umanip_ros.core.teleop.recording import RecordingSession
from umanip_ros.core.teleop.shaping import CommandHold, CommandShaper
from umanip_ros.core.teleop.spacenav import ButtonGestures


#: The relay's settings, name -> (default, meaning): the ``teleop_relay`` node's parameters
#: besides those of every sender (``nodes.run.SENDER_PARAMETERS``).  The scales make the space
#: mouse driver's full deflection (1.0 with its default scales) the largest speed.
PARAMETERS = {
    'rate_hz': (100.0, f'republish rate of {COMMAND_TOPIC} (Hz)'),
    'input_timeout': (0.1, f's without {SPACENAV_TWIST_TOPIC} after which the command is zero'),
    'pose_timeout': (0.1, f's without {POSE_TOPIC} after which the command is zero'),
    'linear_scale': (0.1, f'm/s of command per unit of {SPACENAV_TWIST_TOPIC} linear'),
    'angular_scale': (0.1, f'rad/s of command per unit of {SPACENAV_TWIST_TOPIC} angular'),
    'dead_band': (0.005, 'input components below this magnitude count as zero (input units)'),
    'max_linear': (0.1, 'largest linear speed (norm) of the command, m/s'),
    'max_angular': (0.1, 'largest angular speed (norm) of the command, rad/s'),
    'axes': (list(DEFAULT_ACTION), 'twist fields the teacher commands; the others are held'),
    'output_dir': ('umanip_demos', 'folder of the sessions (relative: to the working directory)'),
    'session': ('', 'session folder name; empty: session_<YYYYmmdd_HHMMSS>'),
    'storage': (DEFAULT_STORAGE, 'bag storage: mcap or sqlite3'),
    'command_owner': ('', f'who drives {COMMAND_TOPIC}: empty the relay, else the source named '
                          '(the relay is silent); set by that source'),
}


def check_owner(current, new):
    """Refuse (:class:`ConfigError`) to hand the command topic from one other source to another.

    ``''`` is the relay itself.  Any source may take the topic from the relay and give it back
    (``''``), and may claim it again while it holds it; a second source is refused until the
    first has given it back, so two of them can never drive the arm at once.
    """
    if not isinstance(new, str):
        raise ConfigError(f'expected the name of a command source, got {new!r}')
    if new and current and new != current:
        raise ConfigError(f'{COMMAND_TOPIC} is driven by {current}; it must give it back '
                          '(command_owner \'\') first')
    return new


class Relay:
    """The relay between the space mouse and the robot.

    Parameters
    ----------
    shaper : CommandShaper
    hold : CommandHold
    sender : TaskCommand
        Makes the driver's twist of the teacher's command and the poses.
    session : RecordingSession
    send : callable
        ``send(twist6)`` publishes a command (called under the relay's lock).
    clock : callable
        ``clock()`` the time in integer ns (the node's clock).

    Attributes
    ----------
    stats : dict
        Counters: ``inputs``, ``bad_inputs``, ``published``, ``poses``, ``bad_poses``.
    status : str
        The sender's status of the last command (``'ok'``, ``'clamped'``, ``'no pose'``,
        ``'stale'``), or ``'silent'`` while another source drives.
    """

    def __init__(self, shaper, hold, sender, session, send, clock):
        self.shaper, self.hold, self.sender, self.session = shaper, hold, sender, session
        self._send, self._clock = send, clock
        self._gestures = ButtonGestures()
        self._lock = threading.Lock()
        self._was_fresh = False
        self._input_sent = False    # an input's command went out since the last tick
        self.owner = ''
        self.status = 'no pose'
        self.stats = {'inputs': 0, 'bad_inputs': 0, 'published': 0, 'poses': 0, 'bad_poses': 0}

    def input(self, twist6):
        """A space-mouse twist: sends its command now; returns why it was refused, or None."""
        with self._lock:
            t_ns = self._clock()
            self.stats['inputs'] += 1
            try:
                command, problem = self.shaper.shape_floats(twist6), None
            except DataError as err:
                self.stats['bad_inputs'] += 1
                self.hold.clear()
                command = list(ZERO_FLOATS)
                problem = f'{err}; sending zero ({self.stats["bad_inputs"]} bad inputs so far)'
            else:
                self.hold.update(t_ns, command)
                self._was_fresh = True
            self._input_sent = self._record_and_send(t_ns, command)
            return problem

    def tick(self):
        """Send the latest command (zero when stale); returns True when it just went stale.

        The command is recorded at every tick, but sent only when no input was sent since the
        last tick: inputs at the tick's rate or faster (the space mouse's events, up to 1 kHz)
        keep the driver's stream steady by themselves, and a repeat between two of them would
        only double the relay's work.  So the driver gets a command at least every two tick
        periods, and a stale input's zero at once.
        """
        with self._lock:
            t_ns = self._clock()
            command, fresh = self.hold.current(t_ns)
            went_stale = self._was_fresh and not fresh
            self._was_fresh = fresh
            self._record_and_send(t_ns, command, send=not (fresh and self._input_sent))
            self._input_sent = False
            return went_stale

    def _record_and_send(self, t_ns, command, send=True):
        """Record the teacher's ``command``, and with ``send`` send it; returns whether it was
        sent."""
        if self.owner:
            self.status = 'silent'
            return False
        if send:
            twist, self.status = self.sender.command_floats(t_ns, command)
            self._send(twist)
            self.stats['published'] += 1
        self.session.record_command(t_ns, command)
        return send

    def hand_over(self, owner):
        """Let ``owner`` drive the arm (``''``: the relay again), see :func:`check_owner`.

        Handing the topic to another source sends one zero first, so the arm stops rather than
        keeps the relay's last command until the new source's first one.
        """
        with self._lock:
            owner = check_owner(self.owner, owner)
            if owner and not self.owner:
                self._send(ZERO_TWIST)
                self.stats['published'] += 1
            self.owner = owner

    def pose(self, pose7, frame_id, cdr, feedback=True, record=True):
        """A pose (``x y z qx qy qz qw`` in ``frame_id``; ``cdr()`` gives the message's bytes).

        With ``feedback`` the sender's feedback takes it; with ``record`` it is recorded while a
        demonstration is (the node does both with every pose).  Returns why it was refused, or
        None; a pose refused for the feedback stops it (zero until a good one comes) and is
        counted.
        """
        with self._lock:
            t_ns = self._clock()
            try:
                if frame_id != POSE_FRAME:
                    raise DataError(f'frame_id {frame_id!r}; expected {POSE_FRAME!r}')
                if feedback:
                    self.sender.pose(t_ns, pose7)
                else:
                    check_pose(pose7)
            except DataError as err:
                if not feedback:
                    return f'not recording a pose ({err})'
                self.stats['bad_poses'] += 1
                self.sender.forget()
                return (f'ignoring a pose ({err}); sending zero until a good one comes '
                        f'({self.stats["bad_poses"]} so far)')
            if record and self.session.recording is not None:
                self.stats['poses'] += 1
                self.session.record_pose(t_ns, cdr())
            return None

    def buttons(self, buttons):
        """A ``Joy.buttons`` state; returns ``(gesture, Outcome)`` once a gesture is complete."""
        gesture = self._gestures.update(buttons)
        return None if gesture is None else (gesture, self.session.apply(gesture))


def relay_from_parameters(params, send, clock, log=None, offered_qos=None):
    """The :class:`Relay` of the ``teleop_relay`` node's parameter values ``params`` (those of
    :data:`PARAMETERS` and of every sender); ``send``, ``clock`` as for :class:`Relay`, ``log``
    and ``offered_qos`` for its :class:`RecordingSession`."""
    p = params
    shaper = CommandShaper(p['linear_scale'], p['angular_scale'], p['dead_band'], p['max_linear'],
                           p['max_angular'], p['axes'])
    sender = TaskCommand(shaper.axes, p['max_linear'], p['max_angular'], p['pose_timeout'],
                         **sender_options(p))
    session = RecordingSession(p['output_dir'], p['session'], p['storage'], log=log,
                               offered_qos=offered_qos)
    return Relay(shaper, CommandHold(p['input_timeout']), sender, session, send, clock)
