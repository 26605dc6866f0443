"""The KUKA LBR iiwa 7 R800 in numpy: joint names, limits, kinematics and inverse kinematics.

This is the one home of the arm's model.  The chain below is the one in ``urdf/iiwa7.urdf``
(which the simulator loads; a test checks that the two agree): joint frames as in lbr_description,
axes A1..A7 = z, y, z, -y, z, y, z, base to A2 0.340 m, A2 to A4 0.400 m, A4 to A6 0.400 m, A6 to
``lbr_link_ee`` 0.126 m, so the end effector sits at (0, 0, 1.266) m in the zero configuration.
Poses are those of ``lbr_link_ee`` in ``lbr_link_0``; quaternions are (x, y, z, w).  Functions
accept a batch of configurations (leading axes) wherever that costs nothing extra.  The paper's
task keeps the tool pointing down at a horizontal plane, hence :data:`TOOL_DOWN` and
:func:`inverse_kinematics_plane`.  scipy is imported by the few functions that need it (a batch of
rotations, a rotation near pi): the parent process of ``umanip curate`` imports this module and
never needs scipy, half a second of its start.
"""

import math

import numpy as np

from umanip_ros.core.data.schema import (
    BagSource, COMMAND_TOPIC, JOINT_STATE_TOPIC, POSE_TOPIC, TOOL_DOWN_QUAT)
from umanip_ros.core.errors import ConfigError, DataError
from umanip_ros.core.paths import urdf_dir

JOINT_NAMES = ('lbr_A1', 'lbr_A2', 'lbr_A3', 'lbr_A4', 'lbr_A5', 'lbr_A6', 'lbr_A7')
N_JOINTS = 7

# Symmetric limits of the KUKA data sheet (rad, rad/s, N m): |q_i| <= POSITION_LIMITS[i] and
# |dq_i| <= VELOCITY_LIMITS[i].
POSITION_LIMITS = np.radians([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0])
LOWER_LIMITS = -POSITION_LIMITS
UPPER_LIMITS = POSITION_LIMITS
VELOCITY_LIMITS = np.radians([98.0, 98.0, 100.0, 130.0, 140.0, 180.0, 180.0])
EFFORT_LIMITS = np.array([176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0])
# Inverse kinematics and the twist controller keep this far (rad) from the position limits, the
# way lbr_description's limits are a degree stricter than KUKA's.
JOINT_MARGIN = np.radians(3.0)

# Joint i's frame in its parent link's frame (all rpy = 0), and its axis in its own frame.  The
# y offsets (0.0105, 0.0707) cancel pairwise; they are kept so that link frames match the URDF.
JOINT_ORIGINS = np.array([
    [0.0, 0.0, 0.1475],
    [0.0, -0.0105, 0.1925],
    [0.0, 0.0105, 0.2075],
    [0.0, 0.0105, 0.1925],
    [0.0, -0.0105, 0.2075],
    [0.0, -0.0707, 0.1925],
    [0.0, 0.0707, 0.091],
])
JOINT_AXES = np.array([
    [0.0, 0.0, 1.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, -1.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
])
_AXIS_KIND = ('z', 'y', 'z', '-y', 'z', 'y', 'z')
_ORIGINS = tuple(tuple(float(v) for v in o) for o in JOINT_ORIGINS)
# lbr_link_ee (the flange) in lbr_link_7.
EE_OFFSET = np.array([0.0, 0.0, 0.035])
_EE_OFFSET_Z = float(EE_OFFSET[2])

# An elbow-up, tool-down posture above the middle of the working plane (x ~ 0.55 m, z ~ 0.30 m):
# the seed of the inverse kinematics and the posture the redundancy resolution pulls towards, far
# from every joint limit.
Q_REST = np.array([0.0, 0.6, 0.0, -1.6, 0.0, 0.94, 0.0])


def urdf_path():
    """Path of ``iiwa7.urdf`` in the package's share folder."""
    return urdf_dir() / 'iiwa7.urdf'


def _check_q(q, name='q'):
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 0 or q.shape[-1] != N_JOINTS:
        raise DataError(f'{name}: expected joint positions of shape (..., {N_JOINTS}), '
                        f'got shape {q.shape}')
    if not np.all(np.isfinite(q)):
        raise DataError(f'{name}: joint positions hold NaN or inf')
    return q


def _axis_rotations(q):
    """Rotation matrices (..., 7, 3, 3) of every joint by its angle about its own axis."""
    k = JOINT_AXES
    skew = np.zeros((N_JOINTS, 3, 3))
    skew[:, 0, 1], skew[:, 0, 2] = -k[:, 2], k[:, 1]
    skew[:, 1, 0], skew[:, 1, 2] = k[:, 2], -k[:, 0]
    skew[:, 2, 0], skew[:, 2, 1] = -k[:, 1], k[:, 0]
    s = np.sin(q)[..., None, None]
    c = np.cos(q)[..., None, None]
    # Rodrigues' formula, exact for the unit axes above.
    return np.eye(3) + s * skew + (1.0 - c) * (skew @ skew)


def chain(q):
    """Every joint's position and axis in the base frame, and the end effector's pose.

    Parameters
    ----------
    q : array_like, shape (..., 7)
        Joint positions in rad.

    Returns
    -------
    joint_positions : ndarray, shape (..., 7, 3)
    joint_axes : ndarray, shape (..., 7, 3)
        Unit axes in the base frame (the sign of A4's -y included).
    position : ndarray, shape (..., 3)
        ``lbr_link_ee`` in ``lbr_link_0`` in m.
    rotation : ndarray, shape (..., 3, 3)
    """
    q = _check_q(q)
    if q.ndim == 1:
        return tuple(np.array(a) for a in _chain_one(q))
    rotations = _axis_rotations(q)
    batch = q.shape[:-1]
    rotation = np.broadcast_to(np.eye(3), batch + (3, 3))
    position = np.zeros(batch + (3,))
    joint_positions = np.empty(batch + (N_JOINTS, 3))
    joint_axes = np.empty(batch + (N_JOINTS, 3))
    for i in range(N_JOINTS):
        position = position + rotation @ JOINT_ORIGINS[i]
        joint_positions[..., i, :] = position
        joint_axes[..., i, :] = rotation @ JOINT_AXES[i]
        rotation = rotation @ rotations[..., i, :, :]
    position = position + rotation @ EE_OFFSET
    return joint_positions, joint_axes, position, rotation


def _chain_one(q):
    # The same chain for one configuration in plain floats: the controller runs it every cycle,
    # and on 3-vectors numpy's per-call overhead costs more than the arithmetic.  The running
    # rotation is kept as its columns x, y, z; a rotation about z mixes x and y, about y z and x.
    x0, x1, x2, y0, y1, y2, z0, z1, z2 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    px = py = pz = 0.0
    joint_positions = []
    joint_axes = []
    for i, angle in enumerate(q.tolist()):
        ox, oy, oz = _ORIGINS[i]
        px += x0 * ox + y0 * oy + z0 * oz
        py += x1 * ox + y1 * oy + z1 * oz
        pz += x2 * ox + y2 * oy + z2 * oz
        joint_positions.append((px, py, pz))
        c, s = math.cos(angle), math.sin(angle)
        kind = _AXIS_KIND[i]
        if kind == 'z':
            joint_axes.append((z0, z1, z2))
            x0, x1, x2, y0, y1, y2 = (c * x0 + s * y0, c * x1 + s * y1, c * x2 + s * y2,
                                      c * y0 - s * x0, c * y1 - s * x1, c * y2 - s * x2)
        else:
            if kind == 'y':
                joint_axes.append((y0, y1, y2))
            else:
                joint_axes.append((-y0, -y1, -y2))
                s = -s
            z0, z1, z2, x0, x1, x2 = (c * z0 + s * x0, c * z1 + s * x1, c * z2 + s * x2,
                                      c * x0 - s * z0, c * x1 - s * z1, c * x2 - s * z2)
    d = _EE_OFFSET_Z
    position = (px + z0 * d, py + z1 * d, pz + z2 * d)
    rotation = ((x0, y0, z0), (x1, y1, z1), (x2, y2, z2))
    return joint_positions, joint_axes, position, rotation


def ee_transform(q):
    """Position (..., 3) and rotation matrix (..., 3, 3) of ``lbr_link_ee`` in ``lbr_link_0``."""
    _, _, position, rotation = chain(q)
    return position, rotation


def forward_kinematics(q, tool_offset=None):
    """Pose of ``lbr_link_ee`` (or of a tool point fixed to it) in ``lbr_link_0``.

    Parameters
    ----------
    q : array_like, shape (..., 7)
        Joint positions in rad.
    tool_offset : array_like, shape (3,), optional
        The tool centre point in ``lbr_link_ee``, m; the pose is the TCP's (same orientation as
        the flange).  None: the flange.

    Returns
    -------
    position : ndarray, shape (..., 3)
        In m.
    quaternion : ndarray, shape (..., 4)
        (x, y, z, w), the sign chosen with w >= 0.
    """
    position, rotation = ee_transform(q)
    if tool_offset is not None:
        position = position + rotation @ np.asarray(tool_offset, dtype=np.float64)
    if rotation.ndim == 2:
        return position, matrix_to_quaternion(rotation)
    from scipy.spatial.transform import Rotation
    quat = Rotation.from_matrix(rotation.reshape(-1, 3, 3)).as_quat(canonical=True)
    return position, quat.reshape(rotation.shape[:-2] + (4,))


def pose_fields(q):
    """:func:`forward_kinematics` as rows of the bag schema's pose fields
    ``x y z qx qy qz qw``: (..., 7)."""
    position, quat = forward_kinematics(q)
    return np.concatenate([position, quat], axis=-1)


def bag_source(command_topic=COMMAND_TOPIC, pose_topic=POSE_TOPIC,
               joint_topic=JOINT_STATE_TOPIC):
    """Where a bag of this arm holds its samples; a bag without ``pose_topic`` gives the poses
    from its joint states on ``joint_topic`` by :func:`forward_kinematics`."""
    return BagSource(command_topic, pose_topic, joint_topic, JOINT_NAMES, pose_fields)


def matrix_to_quaternion(rotation):
    """The quaternion (x, y, z, w), w >= 0, of one rotation matrix (3, 3).

    Shepperd's method in plain floats: ``ee_pose`` and the senders convert one pose per control
    cycle, where scipy's per-call overhead is most of the cost.
    """
    (a, b, c), (d, e, f), (g, h, i) = np.asarray(rotation, dtype=np.float64).tolist()
    trace = a + e + i
    if trace >= max(a, e, i):
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        quat = ((h - f) / s, (c - g) / s, (d - b) / s, 0.25 * s)
    elif a >= e and a >= i:
        s = 2.0 * math.sqrt(max(1.0 + a - e - i, 0.0))
        quat = (0.25 * s, (b + d) / s, (c + g) / s, (h - f) / s)
    elif e >= i:
        s = 2.0 * math.sqrt(max(1.0 - a + e - i, 0.0))
        quat = ((b + d) / s, 0.25 * s, (f + h) / s, (c - g) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 - a - e + i, 0.0))
        quat = ((c + g) / s, (f + h) / s, 0.25 * s, (d - b) / s)
    quat = np.array(quat)
    quat /= math.sqrt(float(np.dot(quat, quat)))
    # One of the two equal quaternions of a rotation: w >= 0 (scipy's canonical choice; at
    # w == 0 the first non-zero component is made positive).
    nonzero = quat[np.abs(quat) > 1e-12]
    if quat[3] < 0.0 or (quat[3] == 0.0 and nonzero.size and nonzero[0] < 0.0):
        quat = -quat
    return quat


def quaternion_to_matrix(quat):
    """The rotation matrix (3, 3) of a quaternion (x, y, z, w), normalised first.

    Raises
    ------
    DataError
        The quaternion is not 4 finite numbers of non-zero norm.
    """
    return np.array(quaternion_rows(np.asarray(quat, dtype=np.float64).reshape(-1).tolist()))


#: Rotations whose angle's cosine is below this (beyond about 177.4 degrees) have their
#: logarithm from scipy: nearer pi the closed form's axis and angle are lost in rounding.
NEAR_PI_COS = -0.999


def quaternion_rows(quat):
    """:func:`quaternion_to_matrix` of 4 plain floats (x, y, z, w), as three row lists: the
    senders' path, a pose at a time, where numpy's cost per call is most of the work.

    Raises
    ------
    DataError
        The quaternion is not 4 finite numbers of non-zero norm.
    """
    x, y, z, w = quat if len(quat) == 4 else (math.nan,) * 4
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm) or norm < 1e-9:
        raise DataError(f'quaternion: expected 4 finite numbers (x, y, z, w) of non-zero norm, '
                        f'got {list(quat)!r}')
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return [[1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
            [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
            [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)]]


# The tool pointing down (``schema.TOOL_DOWN_QUAT``) as a rotation matrix, diag(-1, 1, -1).
TOOL_DOWN = quaternion_to_matrix(TOOL_DOWN_QUAT)


def orientation_error_rows(rotation, target):
    """:func:`orientation_error` of one rotation and target given as row lists (3 x 3 floats),
    as a tuple of three floats."""
    (r0, r1, r2), (t0, t1, t2) = rotation, target       # relative = target @ rotation.T
    a, b, c = (t0[0] * r[0] + t0[1] * r[1] + t0[2] * r[2] for r in (r0, r1, r2))
    d, e, f = (t1[0] * r[0] + t1[1] * r[1] + t1[2] * r[2] for r in (r0, r1, r2))
    g, h, i = (t2[0] * r[0] + t2[1] * r[1] + t2[2] * r[2] for r in (r0, r1, r2))
    return _log_rows(((a, b, c), (d, e, f), (g, h, i)))


def jacobian(q):
    """Geometric Jacobian of ``lbr_link_ee`` in the base frame.

    Parameters
    ----------
    q : array_like, shape (..., 7)

    Returns
    -------
    ndarray, shape (..., 6, 7)
        Rows 0-2 map joint velocities onto the end effector's linear velocity (m/s), rows 3-5 onto
        its angular velocity (rad/s), both expressed in ``lbr_link_0``.
    """
    return kinematics(q)[2]


def orientation_error(rotation, target):
    """Rotation vector (..., 3) that turns ``rotation`` into ``target``, in the base frame.

    The logarithm of ``target @ rotation.T``, in closed form (the controller calls this every
    cycle); angles near pi (cosine below ``NEAR_PI_COS``), where the closed form loses the
    axis and, with a cosine that rounds to -1, the angle, go to scipy.
    """
    relative = np.asarray(target) @ np.swapaxes(np.asarray(rotation), -1, -2)
    if relative.ndim == 2:
        return _log_one(relative)
    skew = relative - np.swapaxes(relative, -1, -2)
    vee = 0.5 * np.stack([skew[..., 2, 1], skew[..., 0, 2], skew[..., 1, 0]], axis=-1)
    cos = np.clip((np.trace(relative, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    sin = np.sin(angle)
    small = sin < 1e-9
    scale = np.where(small, 1.0, angle / np.where(small, 1.0, sin))
    result = vee * scale[..., None]
    near_pi = cos < NEAR_PI_COS
    if np.any(near_pi):
        from scipy.spatial.transform import Rotation
        flat = Rotation.from_matrix(relative[near_pi].reshape(-1, 3, 3)).as_rotvec()
        result[near_pi] = flat
    return result


def _log_one(relative):
    return np.array(_log_rows(relative.tolist()))


def _log_rows(relative):
    """The rotation vector (a tuple) of one rotation matrix given as three rows."""
    (a, b, c), (d, e, f), (g, h, i) = relative
    vee = (0.5 * (h - f), 0.5 * (c - g), 0.5 * (d - b))
    cos = min(1.0, max(-1.0, (a + e + i - 1.0) / 2.0))
    if cos < NEAR_PI_COS:
        from scipy.spatial.transform import Rotation
        return tuple(Rotation.from_matrix(np.array(relative)).as_rotvec().tolist())
    angle = math.acos(cos)
    sin = math.sin(angle)
    if sin < 1e-9:
        return vee
    k = angle / sin
    return (vee[0] * k, vee[1] * k, vee[2] * k)


def damped_least_squares(jac, damping, singular_threshold=None):
    """The damped pseudo-inverse of Jacobians (..., m, n) and the projector onto their null space.

    The pseudo-inverse is ``V diag(s / (s^2 + lambda^2)) U^T`` from the singular values ``s``:
    damping keeps joint velocities bounded near singularities, at the price of a small tracking
    error there (the damped least-squares solution of Wampler / Nakamura).  Without
    ``singular_threshold`` the damping is constant, ``lambda = damping``; with it, there is none
    while the smallest singular value is above the threshold (tracking is exact away from
    singularities) and it grows to ``damping`` as that value falls to zero.  The null-space
    projector ``I - V V^T`` is the undamped one: a damped projector leaks part of a null-space
    motion into the task and leaves a steady error.

    Returns
    -------
    pinv : ndarray, shape (..., n, m)
    projector : ndarray, shape (..., n, n)
    """
    u, s, vt = np.linalg.svd(np.asarray(jac, dtype=np.float64), full_matrices=False)
    if singular_threshold is None:
        lam2 = damping ** 2
    else:
        smallest = s[..., -1:]
        lam2 = np.where(smallest < singular_threshold,
                        damping ** 2 * (1.0 - (smallest / singular_threshold) ** 2), 0.0)
    v = np.swapaxes(vt, -1, -2)
    pinv = (v * (s / (s * s + lam2))[..., None, :]) @ np.swapaxes(u, -1, -2)
    projector = np.eye(v.shape[-2]) - v @ vt
    return pinv, projector


def redundancy_step(q, projector, gain, q_rest=Q_REST):
    """Joint velocity in the null space (``projector``) that pulls ``q`` towards ``q_rest``.

    The iiwa has one joint more than the task needs; without this the elbow drifts wherever the
    least-squares solution takes it, towards joint limits over a long teleoperation.
    """
    return gain * (projector @ (np.asarray(q_rest) - q)[..., None])[..., 0]


def kinematics(q):
    """Position (..., 3), rotation (..., 3, 3) and Jacobian (..., 6, 7) of the end effector.

    One pass of the chain serves all three: the controller needs them every cycle.
    """
    q = _check_q(q)
    if q.ndim == 1:
        joint_positions, joint_axes, position, rotation = _chain_one(q)
        ex, ey, ez = position
        columns = [(ay * (ez - pz) - az * (ey - py), az * (ex - px) - ax * (ez - pz),
                    ax * (ey - py) - ay * (ex - px), ax, ay, az)
                   for (px, py, pz), (ax, ay, az) in zip(joint_positions, joint_axes)]
        return np.array(position), np.array(rotation), np.array(columns).T
    joint_positions, joint_axes, position, rotation = chain(q)
    linear = np.cross(joint_axes, position[..., None, :] - joint_positions)
    jac = np.concatenate([np.swapaxes(linear, -1, -2), np.swapaxes(joint_axes, -1, -2)], axis=-2)
    return position, rotation, jac


def inverse_kinematics(position, rotation=TOOL_DOWN, q_seed=None, max_iter=300, tol=1e-6,
                       damping=0.02, null_gain=0.1, joint_margin=JOINT_MARGIN):
    """Joint positions putting ``lbr_link_ee`` at a pose, by damped least-squares iterations.

    Parameters
    ----------
    position : array_like, shape (..., 3)
        Target position in ``lbr_link_0``, m.  A batch is solved at once.
    rotation : array_like, shape (3, 3) or (..., 3, 3)
        Target orientation; the tool pointing down by default.
    q_seed : array_like, shape (7,) or (..., 7), optional
        Start of the iterations; :data:`Q_REST` by default.  The solution stays in the seed's
        posture family (elbow up for the default).
    max_iter : int
    tol : float
        Stop when every position error is below ``tol`` m and every orientation error below
        ``10 * tol`` rad.
    damping : float
        Damping of the pseudo-inverse.
    null_gain : float
        Pull towards :data:`Q_REST` in the null space, per iteration.
    joint_margin : float
        Iterates are kept this far (rad) inside the joint limits.

    Returns
    -------
    q : ndarray, shape (..., 7)
    position_error : ndarray, shape (...)
        Remaining distance to the target position, m.
    orientation_error : ndarray, shape (...)
        Remaining rotation angle to the target orientation, rad.
    """
    target = np.asarray(position, dtype=np.float64)
    if target.ndim == 0 or target.shape[-1] != 3 or not np.all(np.isfinite(target)):
        raise DataError(f'position: expected finite positions of shape (..., 3), got {target!r}')
    batch = target.shape[:-1]
    target_rotation = np.broadcast_to(np.asarray(rotation, dtype=np.float64), batch + (3, 3))
    seed = Q_REST if q_seed is None else _check_q(q_seed, 'q_seed')
    q = np.array(np.broadcast_to(seed, batch + (N_JOINTS,)))
    lower, upper = LOWER_LIMITS + joint_margin, UPPER_LIMITS - joint_margin
    q = np.clip(q, lower, upper)
    for _ in range(max_iter):
        joint_positions, joint_axes, ee_position, ee_rotation = chain(q)
        error_position = target - ee_position
        error_rotation = orientation_error(ee_rotation, target_rotation)
        distance = np.linalg.norm(error_position, axis=-1)
        angle = np.linalg.norm(error_rotation, axis=-1)
        if np.all(distance < tol) and np.all(angle < 10.0 * tol):
            break
        # Short steps keep the linearisation valid far from the target.
        error_position *= np.minimum(1.0, 0.1 / np.maximum(distance, 1e-12))[..., None]
        error_rotation *= np.minimum(1.0, 0.3 / np.maximum(angle, 1e-12))[..., None]
        error = np.concatenate([error_position, error_rotation], axis=-1)
        pinv, projector = damped_least_squares(jacobian(q), damping)
        dq = (pinv @ error[..., None])[..., 0] + redundancy_step(q, projector, null_gain)
        q = np.clip(q + dq, lower, upper)
    ee_position, ee_rotation = ee_transform(q)
    distance = np.linalg.norm(target - ee_position, axis=-1)
    angle = np.linalg.norm(orientation_error(ee_rotation, target_rotation), axis=-1)
    return q, distance, angle


def inverse_kinematics_plane(xy, z, q_seed=None, tolerance=1e-4):
    """Joint positions with the tool pointing down at plane point(s) ``(x, y, z)``.

    Parameters
    ----------
    xy : array_like, shape (2,) or (n, 2)
        Point(s) in ``lbr_link_0``, m.
    z : float
        Height of the plane, m.
    q_seed : array_like, shape (7,), optional
        See :func:`inverse_kinematics`.
    tolerance : float
        Largest accepted position error in m (and orientation error in rad).

    Returns
    -------
    ndarray, shape (7,) or (n, 7)

    Raises
    ------
    ConfigError
        If a point cannot be reached tool-down within ``tolerance``.
    """
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim not in (1, 2) or xy.shape[-1] != 2:
        raise DataError(f'xy: expected plane points of shape (2,) or (n, 2), got {xy.shape}')
    position = np.concatenate([xy, np.full(xy.shape[:-1] + (1,), float(z))], axis=-1)
    q, distance, angle = inverse_kinematics(position, TOOL_DOWN, q_seed)
    bad = (distance > tolerance) | (angle > tolerance)
    if np.any(bad):
        first = np.atleast_2d(position)[np.atleast_1d(bad)][0]
        raise ConfigError(f'plane point {np.round(first, 4).tolist()} m is not reachable with the '
                          f'tool pointing down (position error {np.max(distance) * 1e3:.1f} mm, '
                          f'orientation error {np.degrees(np.max(angle)):.2f} deg)')
    return q
