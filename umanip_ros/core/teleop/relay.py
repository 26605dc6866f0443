"""The teleop relay's logic: input in, command out at once and at a steady rate, all recorded.

Every space-mouse input is shaped (:class:`.shaping.CommandShaper`) and sent as the command at
once; a tick repeats the latest command for the robot's controller, which expects a steady
stream, and sends zero once the input is stale (:class:`.shaping.CommandHold`) or after an input
that is not finite.  While a demonstration is recorded (:class:`.recording.RecordingSession`),
every command sent and every valid pose go into its bag; the space mouse's button gestures
start, stop and discard demonstrations.  A lock keeps the input thread and the ticks apart, so
that the commands are sent, stamped and recorded in one order.
"""

import threading

import numpy as np

from umanip_ros.core.data.schema import (
    COMMAND_TOPIC, DEFAULT_STORAGE, POSE_FRAME, SPACENAV_TWIST_TOPIC, TWIST_FIELDS)
from umanip_ros.core.errors import DataError
from umanip_ros.core.teleop.spacenav import ButtonGestures


#: The relay's settings, name -> (default, meaning): the ``teleop_relay`` node's parameters.
PARAMETERS = {
    'rate_hz': (100.0, f'republish rate of {COMMAND_TOPIC} (Hz)'),
    'input_timeout': (0.1, f's without {SPACENAV_TWIST_TOPIC} after which the command is zero'),
    'linear_scale': (1.0, f'm/s of command per unit of {SPACENAV_TWIST_TOPIC} linear'),
    'angular_scale': (1.0, f'rad/s of command per unit of {SPACENAV_TWIST_TOPIC} angular'),
    'dead_band': (0.005, 'input components below this magnitude count as zero (input units)'),
    'max_linear': (0.1, 'largest linear speed (norm) of the command, m/s'),
    'max_angular': (0.1, 'largest angular speed (norm) of the command, rad/s'),
    'axes': (list(TWIST_FIELDS), 'twist fields passed on (vx vy vz wx wy wz); the others are 0'),
    'output_dir': ('umanip_demos', 'folder of the sessions (relative: to the working directory)'),
    'session': ('', 'session folder name; empty: session_<YYYYmmdd_HHMMSS>'),
    'storage': (DEFAULT_STORAGE, 'bag storage: mcap or sqlite3'),
}


class Relay:
    """The relay between the space mouse and the robot.

    Parameters
    ----------
    shaper : CommandShaper
    hold : CommandHold
    session : RecordingSession
    send : callable
        ``send(twist6)`` publishes a command (called under the relay's lock).
    clock : callable
        ``clock()`` the time in integer ns (the node's clock).

    Attributes
    ----------
    stats : dict
        Counters: ``inputs``, ``bad_inputs``, ``published``, ``poses``, ``bad_poses``.
    """

    def __init__(self, shaper, hold, session, send, clock):
        self.shaper, self.hold, self.session = shaper, hold, session
        self._send, self._clock = send, clock
        self._gestures = ButtonGestures()
        self._lock = threading.Lock()
        self._was_fresh = False
        self.stats = {'inputs': 0, 'bad_inputs': 0, 'published': 0, 'poses': 0, 'bad_poses': 0}

    def input(self, twist6):
        """A space-mouse twist: sends its command now; returns why it was refused, or None."""
        with self._lock:
            t_ns = self._clock()
            self.stats['inputs'] += 1
            try:
                command, problem = self.shaper.shape(twist6), None
            except DataError as err:
                self.stats['bad_inputs'] += 1
                self.hold.clear()
                command = np.zeros(6)
                problem = f'{err}; sending zero ({self.stats["bad_inputs"]} bad inputs so far)'
            else:
                self.hold.update(t_ns, command)
                self._was_fresh = True
            self._record_and_send(t_ns, command)
            return problem

    def tick(self):
        """Send the latest command (zero when stale); returns True when it just went stale."""
        with self._lock:
            t_ns = self._clock()
            command, fresh = self.hold.current(t_ns)
            went_stale = self._was_fresh and not fresh
            self._was_fresh = fresh
            self._record_and_send(t_ns, command)
            return went_stale

    def _record_and_send(self, t_ns, command):
        self._send(command)
        self.stats['published'] += 1
        self.session.record_command(t_ns, command)

    def pose(self, pose7, frame_id, cdr):
        """A pose (``x y z qx qy qz qw`` in ``frame_id``; ``cdr()`` gives the message's bytes).

        Recorded while a demonstration is; returns why it was refused, or None.
        """
        if self.session.recording is None:
            return None
        t_ns = self._clock()
        if not np.isfinite(pose7).all() or frame_id != POSE_FRAME:
            self.stats['bad_poses'] += 1
            return (f'not recording a pose with frame_id {frame_id!r} (expected {POSE_FRAME!r}) '
                    f'and values {np.asarray(pose7).tolist()} (expected finite) '
                    f'({self.stats["bad_poses"]} so far)')
        self.stats['poses'] += 1
        self.session.record_pose(t_ns, cdr())
        return None

    def buttons(self, buttons):
        """A ``Joy.buttons`` state; returns ``(gesture, Outcome)`` once a gesture is complete."""
        gesture = self._gestures.update(buttons)
        return None if gesture is None else (gesture, self.session.apply(gesture))
