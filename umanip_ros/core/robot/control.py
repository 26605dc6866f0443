"""The two sides of the FRI driver's twist interface: what the senders owe it, and what it does.

The driver's twist controller (lbr_fri_ros2_stack, ``inv_jac_ctrl``) only integrates the damped
pseudo-inverse of the Jacobian: it holds no height, orientation or elbow posture, its clamp to
``max_linear_velocity`` / ``max_angular_velocity`` discards its own result, and by default
(``twist_in_tip_frame``) it reads the twist in the flange's frame.  So every sender of this
package builds its commands with a :class:`TaskCommand`: the task's own axes from the base-frame
command, the other axes held by feedback on the measured pose, :func:`clamp_twist` (the norm of
the linear part to ``max_linear``, of the angular part to ``max_angular``, the direction kept),
and the rotation into the frame the driver reads.  :class:`PolicyController` is the whole logic
of the policy node without ROS: pose in, command out, zero on a stale, missing or non-finite
pose.  :class:`TwistController` is the driver's arithmetic (twist in, joint velocities out),
which the simulated arm runs, with the kinder behaviours of a simulator as options that are off
by default.  A :class:`Watchdog` says whether an input is still fresh.  Times are integer
nanoseconds of whatever clock the caller uses (the node's ROS clock, so ``use_sim_time`` works).
"""

import math
import threading

import numpy as np

from umanip_ros.core import checks
from umanip_ros.core.data.cdr import finite_floats
from umanip_ros.core.data.schema import (
    COMMAND_TOPIC, DEFAULT_ACTION, DEFAULT_STATE, field_columns, POSE_FIELDS, POSE_FRAME,
    POSE_TOPIC, TOOL_DOWN_QUAT, TWIST_FIELDS)
from umanip_ros.core.errors import ConfigError, DataError
from umanip_ros.core.robot import iiwa7

ZERO_TWIST = np.zeros(6)
ZERO_FLOATS = (0.0,) * 6
#: Why a sender sends zero, by the status of :meth:`TaskCommand.command` (and of
#: :meth:`PolicyController.command`): what a node logs.
ZERO_REASONS = {'no pose': 'no valid pose yet', 'stale': 'the pose is stale',
                'bad action': 'the policy gave a non-finite action'}
#: The statuses of a command that moves the robot (every other one is a zero).
ACTING = ('ok', 'clamped')
#: 1/s: a sender corrects a height or orientation error at this rate.  The driver's damping
#: couples a planar command into vz and rotation, which a proportional hold answers with a
#: steady error of that coupling over the gain (a few mm at full speed at the far edge of the
#: plane here).  A higher gain shrinks it but loses the loop to the pose's delay: a gain times
#: delay above about 1.5 oscillates, and faster than real time on a busy machine the pose comes
#: 100-200 ms of sim time late.
HOLD_GAIN = 5.0
#: The driver's damping of its pseudo-inverse (``inv_jac_ctrl.damping``).
DRIVER_DAMPING = 0.2
#: What the simulated driver does when the command stream stops for its timeout: the current
#: controller sends zero joint velocity, older ones stop the controller until it is restarted.
TIMEOUT_ACTIONS = ('zero', 'stop')

#: The parameters of every node that sends commands to the driver (the relay, the policy node),
#: name -> (default, meaning); such a node adds ``plane_z`` (unset: the first pose's height).
SENDER_PARAMETERS = {
    'twist_in_tip_frame': (True, "the driver's inv_jac_ctrl.twist_in_tip_frame (true: the "
                                 'current driver, twists in lbr_link_ee; false: lbr_link_0)'),
    'tool_orientation': (list(TOOL_DOWN_QUAT), 'tool orientation (x y z w) held while no '
                                               'rotation is commanded'),
    'hold_gain': (HOLD_GAIN, '1/s at which the plane and the tool orientation are held'),
}


def sender_options(params):
    """The :class:`TaskCommand` options of a sender node's parameter values ``params``."""
    return {'twist_in_tip_frame': params['twist_in_tip_frame'], 'plane_z': params['plane_z'],
            'orientation': params['tool_orientation'], 'hold_gain': params['hold_gain']}


def clamp_norm(v, limit):
    """``v`` (n,) scaled down to norm ``limit`` if it is longer, keeping its direction.

    A batch (N, n) is clamped row by row, into a new array.
    """
    v = np.asarray(v, dtype=np.float64)
    if v.ndim == 1:
        # Plain floats: the control loops clamp one vector a cycle.
        n = math.sqrt(float(np.dot(v, v)))
        return v * (limit / n) if n > limit else v
    out = v.copy()
    n = np.linalg.norm(v, axis=-1)
    over = n > limit
    out[over] *= (limit / n[over])[:, None]
    return out


def clamp_twist(twist6, max_linear, max_angular):
    """Limit the linear and the angular speed of a twist, keeping each direction.

    Parameters
    ----------
    twist6 : (6,) array_like
        ``vx vy vz wx wy wz``, finite.
    max_linear, max_angular : float
        Largest norm of ``(vx, vy, vz)`` in m/s and of ``(wx, wy, wz)`` in rad/s.

    Returns
    -------
    (6,) ndarray
        A new array; the input is left alone.
    """
    return np.array(clamp_floats(np.asarray(twist6, dtype=np.float64).reshape(6).tolist(),
                                 max_linear, max_angular))


def clamp_floats(x, max_linear, max_angular):
    """:func:`clamp_twist` of six plain floats (a list): ``x`` itself within the limits, else a
    new list.

    The control loops clamp one twist a cycle (the relay a thousand a second), and numpy's cost
    per call is many times the arithmetic on six numbers.
    """
    linear, angular = math.hypot(*x[:3]), math.hypot(*x[3:])
    if linear > max_linear:
        k = max_linear / linear
        x = [x[0] * k, x[1] * k, x[2] * k, *x[3:]]
    if angular > max_angular:
        k = max_angular / angular
        x = [*x[:3], x[3] * k, x[4] * k, x[5] * k]
    return x


class Watchdog:
    """Whether the last input is recent enough to act on.

    Parameters
    ----------
    timeout_s : float
        An input older than this is stale.

    Notes
    -----
    A clock that runs backwards (a simulation restarted, ``use_sim_time`` with a looped bag)
    makes the last input look as if it came from the future; that counts as stale too, so the
    output stays zero until the next input arrives.
    """

    def __init__(self, timeout_s):
        self.timeout_s = checks.positive(timeout_s, 'timeout')
        self._timeout_ns = int(round(self.timeout_s * 1e9))
        self.last_ns = None

    def feed(self, t_ns):
        """Note an input received at ``t_ns``."""
        self.last_ns = int(t_ns)

    def reset(self):
        """Forget the last input: stale until the next :meth:`feed`."""
        self.last_ns = None

    def fresh(self, now_ns):
        """True while the last input is at most ``timeout_s`` old at ``now_ns``."""
        if self.last_ns is None:
            return False
        age = int(now_ns) - self.last_ns
        return 0 <= age <= self._timeout_ns


def check_pose(pose7):
    """The position (3,) and rotation matrix (3, 3) of a pose ``x y z qx qy qz qw``; raises
    :class:`DataError` for values that are not 7 finite numbers of a valid quaternion."""
    p = finite_floats(pose7, 7, 'pose')
    return np.array(p[:3]), iiwa7.quaternion_to_matrix(p[3:])


def rotate_twist(twist6, rotation):
    """``(R v, R w)`` of a twist ``(v, w)`` (6,) for a rotation matrix ``R`` (3, 3)."""
    v = np.asarray(twist6, dtype=np.float64)
    r = np.asarray(rotation, dtype=np.float64)
    return np.concatenate([r @ v[:3], r @ v[3:]])


class TaskCommand:
    """A sender's side of the driver's twist interface: a task command in, the driver's twist out.

    From a command ``u`` in the base frame (``lbr_link_0``, the frame of the poses and of the
    bags), of which only the task's ``axes`` count, every twist sent is built in three steps:

    1. the axes the task leaves alone are held by feedback on the measured pose, at
       ``hold_gain``: a linear axis at its target (z at ``plane_z``; an axis without a target at
       where the first pose was), the angular ones at the tool ``orientation`` (the components
       of the orientation error about those axes);
    2. the sum is clamped (:func:`clamp_twist`), since the driver does not clamp;
    3. with ``twist_in_tip_frame`` (the driver's default) it is rotated by the measured flange
       orientation R into the frame the driver reads it in: the driver moves the flange along
       R^T (R u) = u.

    Without a fresh pose there is nothing to rotate or hold by: the command is zero.

    Parameters
    ----------
    axes : sequence of str
        The twist fields the task commands (``TWIST_FIELDS``), e.g. ``('vx', 'vy')``.
    max_linear, max_angular : float
        Speed limits of :func:`clamp_twist`.
    pose_timeout_s : float
        A pose older than this gives a zero command.
    twist_in_tip_frame : bool
        The driver's ``inv_jac_ctrl.twist_in_tip_frame``: true for the current driver, false for
        older ones (base frame).  It must equal the driver's setting.
    plane_z : float or None
        Height (m) of the plane that a task without ``vz`` moves in; None: the first pose's.
    orientation : (4,) array_like
        The tool orientation (x, y, z, w) that a task without angular axes keeps; tool-down by
        default.
    hold_gain : float
        1/s.
    """

    def __init__(self, axes=DEFAULT_ACTION, max_linear=0.1, max_angular=0.1, pose_timeout_s=0.1,
                 twist_in_tip_frame=True, plane_z=None, orientation=TOOL_DOWN_QUAT,
                 hold_gain=HOLD_GAIN):
        self.axes, columns = field_columns(axes, TWIST_FIELDS, 'axes')
        self.max_linear = checks.positive(max_linear, 'max_linear')
        self.max_angular = checks.positive(max_angular, 'max_angular')
        self.watchdog = Watchdog(checks.positive(pose_timeout_s, 'pose_timeout'))
        self.twist_in_tip_frame = bool(twist_in_tip_frame)
        self.hold_gain = checks.non_negative(hold_gain, 'hold_gain')
        try:
            self.orientation = iiwa7.quaternion_to_matrix(orientation)
        except DataError as err:
            raise ConfigError(f'parameter \'orientation\': {err}') from err
        self._commanded = np.zeros(6, dtype=bool)
        self._commanded[columns] = True
        #: Target position (3,) of the held linear axes; NaN until the first pose fills it in.
        self.target = np.full(3, np.nan)
        if plane_z is not None:
            self.target[2] = checks.number(plane_z, 'plane_z')
        self._held_linear_list = np.nonzero(~self._commanded[:3])[0].tolist()
        self._held_angular_list = np.nonzero(~self._commanded[3:])[0].tolist()
        self._commanded_list = self._commanded.tolist()
        self._orientation_rows = self.orientation.tolist()
        self._target_list = None    # until a pose gives the axes without a target theirs
        self._rows = self._hold = None

    def pose(self, t_ns, pose7):
        """The measured pose (``x y z qx qy qz qw`` in the base frame) received at ``t_ns``.

        The hold's feedback is computed here, once per pose, so that a command (the relay sends
        one per space-mouse input, up to 1 kHz) only adds and rotates; all on plain floats.
        Raises :class:`DataError` for values that are not 7 finite numbers of a valid
        quaternion, and then forgets the pose before (the next command is zero).
        """
        try:
            p = finite_floats(pose7, 7, 'pose')
            rows = iiwa7.quaternion_rows(p[3:])
        except DataError:
            self.forget()
            raise
        if self._target_list is None:
            unset = np.isnan(self.target)
            self.target[unset] = np.asarray(p[:3])[unset]
            self._target_list = self.target.tolist()
        hold = [0.0] * 6
        gain, target = self.hold_gain, self._target_list
        for k in self._held_linear_list:
            hold[k] = gain * (target[k] - p[k])
        if self._held_angular_list:
            error = iiwa7.orientation_error_rows(rows, self._orientation_rows)
            for k in self._held_angular_list:
                hold[3 + k] = gain * error[k]
        self._rows, self._hold = rows, hold
        self.watchdog.feed(t_ns)

    def forget(self):
        """Drop the pose: zero until the next :meth:`pose`."""
        self._rows = self._hold = None
        self.watchdog.reset()

    @property
    def rotation(self):
        """The last pose's orientation (3, 3), or None."""
        return None if self._rows is None else np.array(self._rows)

    def command(self, now_ns, task_twist):
        """The twist to send at ``now_ns`` for the base-frame task command ``task_twist`` (6,).

        Returns
        -------
        twist6 : (6,) ndarray
            In the driver's frame.
        status : str
            ``'ok'``, ``'clamped'``, or with a zero twist ``'no pose'`` (none yet, or the last
            one was refused) and ``'stale'``.
        """
        twist, status = self.command_floats(now_ns, task_twist)
        return np.array(twist), status

    def command_floats(self, now_ns, task_twist):
        """:meth:`command` with the twist as a list of six floats: the relay's path, a command
        per space-mouse input (up to 1 kHz), where numpy's cost per call would be most of the
        work.  ``task_twist`` is best a list or tuple of six floats."""
        if self._rows is None:
            return list(ZERO_FLOATS), 'no pose'
        if not self.watchdog.fresh(now_ns):
            return list(ZERO_FLOATS), 'stale'
        if not (isinstance(task_twist, (list, tuple)) and len(task_twist) == 6):
            task_twist = np.asarray(task_twist, dtype=np.float64).reshape(6).tolist()
        u = [float(t) if c else h
             for t, c, h in zip(task_twist, self._commanded_list, self._hold)]
        clamped = clamp_floats(u, self.max_linear, self.max_angular)
        status = 'ok' if clamped is u else 'clamped'
        u = clamped
        if self.twist_in_tip_frame:
            (a, b, c), (d, e, f), (g, h, i) = self._rows
            vx, vy, vz, wx, wy, wz = u
            u = [a * vx + b * vy + c * vz, d * vx + e * vy + f * vz, g * vx + h * vy + i * vz,
                 a * wx + b * wy + c * wz, d * wx + e * wy + f * wz, g * wx + h * wy + i * wz]
        return u, status


class PolicyController:
    """The policy node's logic: the latest pose becomes the command the driver gets.

    The policy's ``state_names_`` pick the state out of the pose (``POSE_FIELDS``) and its
    ``action_names_`` say which twist fields its action sets (``TWIST_FIELDS``), in the base
    frame; the :class:`TaskCommand` of those axes holds the others, clamps and rotates into the
    driver's frame.  A policy saved without names is read as the bag schema's default state
    ``(x, y)`` and action ``(vx, vy)`` when its dimensions fit them.

    Parameters
    ----------
    policy : object
        Anything with ``predict(state) -> action`` and ``state_names_`` / ``action_names_`` /
        ``n_features_in_`` / ``n_actions_`` (``umanip_ros.core.policy.load_policy``).
    max_linear, max_angular : float
        Speed limits of :func:`clamp_twist`.
    pose_timeout_s : float
        A pose older than this gives a zero command.
    pose_frame : str or None
        Expected ``frame_id`` of the poses; None accepts any.
    **hold
        ``twist_in_tip_frame``, ``plane_z``, ``orientation``, ``hold_gain`` of the
        :class:`TaskCommand`.
    """

    def __init__(self, policy, max_linear, max_angular, pose_timeout_s, pose_frame=POSE_FRAME,
                 **hold):
        self.policy = policy
        self.pose_frame = pose_frame
        self.state_names, self._state_cols = field_columns(
            _names(policy, 'state_names_', 'n_features_in_', DEFAULT_STATE), POSE_FIELDS,
            'the policy\'s state_names')
        self.action_names, self._action_cols = field_columns(
            _names(policy, 'action_names_', 'n_actions_', DEFAULT_ACTION), TWIST_FIELDS,
            'the policy\'s action_names')
        self.sender = TaskCommand(self.action_names, max_linear, max_angular, pose_timeout_s,
                                  **hold)
        self._state = None

    @property
    def max_linear(self):
        return self.sender.max_linear

    @property
    def max_angular(self):
        return self.sender.max_angular

    def describe(self, pose_topic=POSE_TOPIC, command_topic=COMMAND_TOPIC):
        """One line on what drives what: the policy's type, its fields and the speed limits."""
        return (f'{type(self.policy).__name__} from ({", ".join(self.state_names)}) of '
                f'{pose_topic} to ({", ".join(self.action_names)}) of {command_topic}, at most '
                f'{self.max_linear:g} m/s and {self.max_angular:g} rad/s')

    def pose(self, t_ns, pose7, frame_id=POSE_FRAME):
        """Take a pose received at ``t_ns``.

        Returns
        -------
        str or None
            Why the pose was refused (non-finite values, another frame), or None.  A refused
            pose also drops the previous one, so the next command is zero.
        """
        p = np.asarray(pose7, dtype=np.float64).reshape(-1)
        problem = None
        if self.pose_frame is not None and frame_id != self.pose_frame:
            problem = f'frame_id is {frame_id!r}; expected {self.pose_frame!r}'
        else:
            try:
                self.sender.pose(t_ns, p)
            except DataError as err:
                problem = str(err)
        if problem is not None:
            self._state = None
            self.sender.forget()
            return problem
        self._state = p[self._state_cols]
        return None

    def command(self, now_ns):
        """The command to send at ``now_ns`` and why.

        Returns
        -------
        twist6 : (6,) ndarray
            In the driver's frame (:class:`TaskCommand`).
        status : str
            ``'ok'``, ``'clamped'``, ``'no pose'`` (none yet, or the last one was refused),
            ``'stale'`` or ``'bad action'`` (the policy gave a non-finite action); every status
            but the first two comes with a zero twist.
        """
        if self._state is None:
            return ZERO_TWIST.copy(), 'no pose'
        if not self.sender.watchdog.fresh(now_ns):
            return ZERO_TWIST.copy(), 'stale'
        try:
            action = np.asarray(self.policy.predict(self._state), dtype=np.float64).reshape(-1)
        except DataError:
            return ZERO_TWIST.copy(), 'bad action'
        if action.shape != (len(self._action_cols),) or not np.all(np.isfinite(action)):
            return ZERO_TWIST.copy(), 'bad action'
        twist = np.zeros(6)
        twist[self._action_cols] = action
        return self.sender.command(now_ns, twist)


def status_change(before, status):
    """``(level, text)`` to log when a command's status goes from ``before`` to ``status``, or
    None: a change between acting and sending zero (or between two reasons for zero), never a
    line per command."""
    if status == before or (status in ACTING and before in ACTING):
        return None
    if status in ACTING:
        return 'info', 'pose received: commanding the robot'
    return 'warn', f'{ZERO_REASONS[status]}: sending zero'


class PolicyGate:
    """The policy node between its two threads: the :class:`PolicyController` that drives,
    whether it may, and what goes out, under one lock.

    The input thread calls :meth:`pose` and :meth:`tick`, the executor :meth:`enable` and
    :meth:`swap`; no command computed before a disable follows the zero that the disable sends,
    and the model changes only while disabled.  ``send(twist6)`` publishes.
    """

    def __init__(self, controller, send):
        self.controller = controller
        self._send = send
        self._lock = threading.Lock()
        self.enabled = False
        self._status = None

    def pose(self, t_ns, pose7, frame_id=POSE_FRAME):
        """:meth:`PolicyController.pose` of the controller driving."""
        return self.controller.pose(t_ns, pose7, frame_id)

    def tick(self, now_ns):
        """A command period: the command goes out while enabled.  Returns what to log of its
        status (:func:`status_change`), or None."""
        with self._lock:
            if not self.enabled:
                return None
            command, status = self.controller.command(now_ns)
            self._send(command)
            change = status_change(self._status, status)
            self._status = status
        return change

    def enable(self, on):
        """Switch on, or off with one zero sent: the robot stops now rather than after the
        driver's command timeout."""
        with self._lock:
            self.enabled, self._status = bool(on), None
            if not on:
                self._send(ZERO_TWIST)

    def swap(self, make):
        """Drive with the controller ``make()`` builds (loading a model, say) from the next
        command on; ConfigError while enabled, before ``make`` is called."""
        with self._lock:
            if self.enabled:
                raise ConfigError('the policy is enabled; disable it (~/enable false) first')
            self.controller = make()


def _names(policy, attr, size_attr, default):
    names = getattr(policy, attr, None)
    if names is not None:
        return tuple(names)
    size = getattr(policy, size_attr, None)
    if size == len(default):
        return default
    raise ConfigError(f'the policy saves no {attr.rstrip("_")} and has {size} columns; expected '
                      f'names out of the bag schema (e.g. {default}) in its config.json')


class TwistController:
    """The driver's twist controller in numpy: twist in, joint velocities out, per cycle.

    As the driver does: the twist, read in the flange's frame (``twist_in_tip_frame``, the
    current driver's default: the flange moves along R^T v, R its orientation) or in the base
    frame (older drivers), times the damped pseudo-inverse ``J^T (J J^T + damping^2 I)^-1`` of
    the base-frame Jacobian.  Nothing is clamped or held.  Kinder than the driver, and off
    unless asked for: ``plane_height`` (the simulator holds the height and the tool orientation
    itself and tracks only vx, vy) and ``posture_gain`` (it pulls the elbow towards
    :data:`iiwa7.Q_REST` in the null space).  What the arm's own controller enforces stays:
    joint velocities within ``velocity_fraction`` of their limits (the whole step scaled, so the
    direction is kept) and no cycle past a position limit less ``joint_margin``.

    Parameters
    ----------
    control_period : float
        s, the cycle the joint step is integrated over (for the position limits).
    twist_in_tip_frame : bool
    damping : float
        The driver's ``inv_jac_ctrl.damping`` (:data:`DRIVER_DAMPING`).  It makes the arm slower
        than commanded and bends the direction where the Jacobian is weak; 0 is the undamped
        pseudo-inverse.
    plane_height : float or None
        z (m) to hold, with ``orientation``, in place of the commanded vz and angular velocity.
    orientation : (3, 3) array
        The orientation held with ``plane_height``, :data:`iiwa7.TOOL_DOWN` by default.
    hold_gain : float
        1/s of that hold.
    posture_gain : float
        1/s, the null-space pull towards :data:`iiwa7.Q_REST`; 0 (the driver) for none.
    joint_margin : float
        rad kept from every position limit.
    velocity_fraction : float
        Joint velocities are kept below this fraction of their limits.
    """

    def __init__(self, control_period=0.01, twist_in_tip_frame=True, damping=DRIVER_DAMPING,
                 plane_height=None, orientation=iiwa7.TOOL_DOWN, hold_gain=HOLD_GAIN,
                 posture_gain=0.0, joint_margin=iiwa7.JOINT_MARGIN, velocity_fraction=0.9):
        self.control_period = checks.positive(control_period, 'control_period')
        self.twist_in_tip_frame = bool(twist_in_tip_frame)
        self.damping = checks.non_negative(damping, 'damping')
        self.plane_height = (None if plane_height is None
                             else checks.number(plane_height, 'plane_height'))
        self.orientation = np.asarray(orientation, dtype=np.float64)
        self.hold_gain = checks.non_negative(hold_gain, 'hold_gain')
        self.posture_gain = checks.non_negative(posture_gain, 'posture_gain')
        self.joint_margin = joint_margin
        self.velocity_fraction = velocity_fraction
        self._damping_matrix = self.damping ** 2 * np.eye(6)

    def task_velocity(self, position, rotation, twist):
        """The 6-D end-effector velocity (base frame) the controller makes of ``twist``."""
        v = np.asarray(twist, dtype=np.float64)
        if self.twist_in_tip_frame:
            v = rotate_twist(v, rotation.T)
        if self.plane_height is None:
            return v
        vz = self.hold_gain * (self.plane_height - position[2])
        w = self.hold_gain * iiwa7.orientation_error(rotation, self.orientation)
        return np.concatenate([v[:2], [vz], w])

    def joint_velocity(self, q, twist):
        """Joint velocity (7,) in rad/s for ``twist`` (6,) at joint positions ``q`` (7,)."""
        position, rotation, jac = iiwa7.kinematics(q)
        v = self.task_velocity(position, rotation, twist)
        if self.posture_gain > 0.0:
            pinv, projector = iiwa7.damped_least_squares(jac, self.damping)
            dq = pinv @ v + iiwa7.redundancy_step(q, projector, self.posture_gain)
        else:
            # The driver's damped pseudo-inverse, in its closed form (one 6x6 solve, no SVD).
            dq = jac.T @ np.linalg.solve(jac @ jac.T + self._damping_matrix, v)
        return self.limit(q, dq)

    def limit(self, q, dq):
        """``dq`` scaled into the velocity limits and cut so one period stays inside the range."""
        limit = self.velocity_fraction * iiwa7.VELOCITY_LIMITS
        peak = np.max(np.abs(dq) / limit)
        if peak > 1.0:
            dq = dq / peak
        dt = self.control_period
        low = (iiwa7.LOWER_LIMITS + self.joint_margin - q) / dt
        high = (iiwa7.UPPER_LIMITS - self.joint_margin - q) / dt
        # Outside the margin (it can only start there) the way back in is allowed, nothing more.
        return np.clip(dq, np.minimum(low, 0.0), np.maximum(high, 0.0))
