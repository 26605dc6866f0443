"""The arm's controllers and command safety: speed clamp, watchdog, policy and twist control.

Every velocity command that leaves a node of this package goes through :func:`clamp_twist`, which
limits the norm of the linear part to ``max_linear`` (m/s) and of the angular part to
``max_angular`` (rad/s), keeping the direction, so a clamped demonstration still points where the
teacher pointed; the simulated arm clamps what it receives with it too.  A :class:`Watchdog` says
whether the input that a command is built from is still fresh; a stale input means a zero
command.  :class:`PolicyController` is the whole logic of the policy node without ROS: pose in,
clamped twist out, zero on a stale, missing or non-finite pose.  :class:`TwistController` is the
driver's twist controller's arithmetic (twist in, joint velocities out), which the simulated arm
runs.  Times are integer nanoseconds of whatever clock the caller uses (the node's ROS clock, so
``use_sim_time`` works).
"""

import math

import numpy as np

from umanip_ros.core import checks
from umanip_ros.core.data.schema import (
    DEFAULT_ACTION, DEFAULT_STATE, field_columns, POSE_FIELDS, POSE_FRAME, TWIST_FIELDS)
from umanip_ros.core.errors import ConfigError, DataError
from umanip_ros.core.robot import iiwa7

ZERO_TWIST = np.zeros(6)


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
    v = np.array(twist6, dtype=np.float64).reshape(6)
    return np.concatenate([clamp_norm(v[:3], max_linear), clamp_norm(v[3:], max_angular)])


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


class PolicyController:
    """The policy node's logic: the latest pose becomes a clamped twist command.

    The policy's ``state_names_`` pick the state out of the pose (``POSE_FIELDS``) and its
    ``action_names_`` say which twist fields its action sets (``TWIST_FIELDS``); the other twist
    fields are zero.  A policy saved without names is read as the bag schema's default state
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
    """

    def __init__(self, policy, max_linear, max_angular, pose_timeout_s, pose_frame=POSE_FRAME):
        self.policy = policy
        self.max_linear = checks.positive(max_linear, 'max_linear')
        self.max_angular = checks.positive(max_angular, 'max_angular')
        self.watchdog = Watchdog(checks.positive(pose_timeout_s, 'pose_timeout'))
        self.pose_frame = pose_frame
        self.state_names, self._state_cols = field_columns(
            _names(policy, 'state_names_', 'n_features_in_', DEFAULT_STATE), POSE_FIELDS,
            'the policy\'s state_names')
        self.action_names, self._action_cols = field_columns(
            _names(policy, 'action_names_', 'n_actions_', DEFAULT_ACTION), TWIST_FIELDS,
            'the policy\'s action_names')
        self._state = None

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
        if p.shape != (7,):
            problem = f'expected 7 pose values, got {p.shape}'
        elif self.pose_frame is not None and frame_id != self.pose_frame:
            problem = f'frame_id is {frame_id!r}; expected {self.pose_frame!r}'
        elif not np.all(np.isfinite(p[self._state_cols])):
            problem = f'state {dict(zip(self.state_names, p[self._state_cols].tolist()))} ' \
                      'is not finite'
        if problem is not None:
            self._state = None
            self.watchdog.reset()
            return problem
        self._state = p[self._state_cols]
        self.watchdog.feed(t_ns)
        return None

    def command(self, now_ns):
        """The command to send at ``now_ns`` and why.

        Returns
        -------
        twist6 : (6,) ndarray
        status : str
            ``'ok'``, ``'clamped'``, ``'no pose'`` (none yet, or the last one was refused),
            ``'stale'`` or ``'bad action'`` (the policy gave a non-finite action); every status
            but the first two comes with a zero twist.
        """
        if self._state is None:
            return ZERO_TWIST.copy(), 'no pose'
        if not self.watchdog.fresh(now_ns):
            return ZERO_TWIST.copy(), 'stale'
        try:
            action = np.asarray(self.policy.predict(self._state), dtype=np.float64).reshape(-1)
        except DataError:
            return ZERO_TWIST.copy(), 'bad action'
        if action.shape != (len(self._action_cols),) or not np.all(np.isfinite(action)):
            return ZERO_TWIST.copy(), 'bad action'
        twist = np.zeros(6)
        twist[self._action_cols] = action
        clamped = clamp_twist(twist, self.max_linear, self.max_angular)
        return clamped, 'clamped' if not np.array_equal(clamped, twist) else 'ok'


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
    """Joint velocities that realise a twist: the twist controller's arithmetic, without pybullet.

    Parameters
    ----------
    control_period : float
        s, the cycle the joint step is integrated over (for the position limits).
    plane_height : float or None
        z of the plane (m).  When given, the commanded vz and angular velocity are replaced by a
        corrective term towards this height and ``orientation`` (the paper's planar task); when
        None, the full twist is tracked as given.
    orientation : (3, 3) array
        The held tool orientation, :data:`iiwa7.TOOL_DOWN` by default.
    height_gain, orientation_gain : float
        1/s: a height or orientation error is corrected at this rate.
    damping, singular_threshold : float
        The damped least-squares step damps by up to ``damping`` as the smallest singular value
        of the Jacobian falls below ``singular_threshold`` (none above it, so tracking is exact
        away from singularities).
    null_gain : float
        1/s, the pull towards :data:`iiwa7.Q_REST` in the null space.
    joint_margin : float
        rad kept from every position limit.
    velocity_fraction : float
        Joint velocities are kept below this fraction of their limits (the whole step is scaled,
        so the Cartesian direction is kept).
    """

    def __init__(self, control_period=0.01, plane_height=None, orientation=iiwa7.TOOL_DOWN,
                 height_gain=5.0, orientation_gain=5.0, max_correction_linear=0.1,
                 max_correction_angular=0.5, damping=0.05, singular_threshold=0.05,
                 null_gain=1.0, joint_margin=iiwa7.JOINT_MARGIN, velocity_fraction=0.9):
        self.control_period = control_period
        self.plane_height = plane_height
        self.orientation = np.asarray(orientation, dtype=np.float64)
        self.height_gain = height_gain
        self.orientation_gain = orientation_gain
        self.max_correction_linear = max_correction_linear
        self.max_correction_angular = max_correction_angular
        self.damping = damping
        self.singular_threshold = singular_threshold
        self.null_gain = null_gain
        self.joint_margin = joint_margin
        self.velocity_fraction = velocity_fraction

    def task_velocity(self, position, rotation, twist):
        """The 6-D end-effector velocity to realise for ``twist`` at this pose."""
        if self.plane_height is None:
            return np.asarray(twist, dtype=np.float64)
        vz = self.height_gain * (self.plane_height - position[2])
        vz = float(np.clip(vz, -self.max_correction_linear, self.max_correction_linear))
        err = iiwa7.orientation_error(rotation, self.orientation)
        w = clamp_norm(self.orientation_gain * err, self.max_correction_angular)
        return np.concatenate([twist[:2], [vz], w])

    def joint_velocity(self, q, twist):
        """Joint velocity (7,) in rad/s for ``twist`` (6,) at joint positions ``q`` (7,)."""
        position, rotation, jac = iiwa7.kinematics(q)
        v = self.task_velocity(position, rotation, twist)
        pinv, projector = iiwa7.damped_least_squares(jac, self.damping, self.singular_threshold)
        dq = pinv @ v + iiwa7.redundancy_step(q, projector, self.null_gain)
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
