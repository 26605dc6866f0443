"""The bag schema: what a demonstration bag holds and how it becomes (state, action) samples.

A demonstration bag is a rosbag2 directory (``metadata.yaml`` plus one ``.mcap`` file, or a
``.db3`` file for sqlite3 storage) with two topics::

    /lbr/command/twist  geometry_msgs/msg/Twist        the action: the velocity command relayed
                                                       to the robot (unstamped)
    /lbr/state/pose     geometry_msgs/msg/PoseStamped  the state: pose of lbr_link_ee in
                                                       lbr_link_0 (header.frame_id 'lbr_link_0')

Other topics may be present and are carried along unchanged.  Field names: a pose gives
``x y z qx qy qz qw`` (position in m, orientation quaternion), a twist gives ``vx vy vz wx wy wz``
(m/s, rad/s).  The state is any selection of pose fields (default ``x y``), the action any
selection of twist fields (default ``vx vy``).  Time base: every message's bag log (receive) time
in ns.  Each command is one sample; its state is the pose linearly interpolated at the command's
log time, and commands before the first or after the last pose are dropped.  Demonstrations: one
bag is one demonstration (the recorder writes one bag per demonstration), and inside a bag a gap of
more than ``MAX_GAP_S`` = 0.5 s between two commands starts a new one, unless the bag's
``metadata.yaml`` custom data marks it as one demonstration (``ONE_DEMONSTRATION_KEY``, written
by the relay's recorder and the offline writer: a gap in such a bag is the machine holding the
recorder up, never the end of a demonstration).  Idle commands: the leading
and trailing runs of all-zero commands of a demonstration (the teacher had not started yet or had
let go) are not samples.  A curated bag (written by ``bag_writer.write_curated``) is marked in its
``metadata.yaml`` custom data with ``CURATED_KEY``; its command topic holds exactly the kept
samples, so no command of it is dropped as idle.  Storage: MCAP by default, sqlite3 read and
written too.  Recordings of other origins read as well: commands may be ``TwistStamped``
(``COMMAND_TYPES``), any topic names can be given (:class:`BagSource`), and a bag without poses
gives them from its joint states when the source carries the arm's kinematics.  Bags written
here carry each topic's offered QoS (``qos_profile``, ``OFFERED_QOS``) and ``ROS_DISTRO``.

This module is also the one home of the names the whole package shares with the robot's driver
and the space mouse's: topics, frames, the default state and action fields, and the tool-down
orientation of the paper's planar task.  It imports rosbags only when a bag is handled, so a node
that needs a topic name does not pay for it.
"""

from dataclasses import dataclass
import functools
from pathlib import PurePath
import re

from umanip_ros.core.errors import ConfigError

# Topics: the FRI driver's (in namespace lbr), the simulator's extra, the space mouse driver's.
COMMAND_TOPIC = '/lbr/command/twist'
JOINT_STATE_TOPIC = '/lbr/joint_states'
POSE_TOPIC = '/lbr/state/pose'
CONTACT_TOPIC = '/lbr/sim/contact'
SPACENAV_TWIST_TOPIC = '/spacenav/twist'
SPACENAV_JOY_TOPIC = '/spacenav/joy'
CLOCK_TOPIC = '/clock'

COMMAND_TYPE = 'geometry_msgs/msg/Twist'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
#: What a command topic may hold: the FRI driver's Twist, or the space mouse's TwistStamped
#: (``use_twist_stamped``), as recorded by ``ros2 bag record``.
COMMAND_TYPES = (COMMAND_TYPE, 'geometry_msgs/msg/TwistStamped')

# Frames: the arm's base and its end effector (the flange); poses are lbr_link_ee in lbr_link_0.
BASE_FRAME = 'lbr_link_0'
EE_FRAME = 'lbr_link_ee'
POSE_FRAME = BASE_FRAME

#: The driver's launch argument ``robot_name``: its namespace and the prefix of its frames and
#: joints.  Every name above is that of the default, ``lbr``.
ROBOT_NAME = 'lbr'
_ROBOT_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')


def robot_names(robot_name=ROBOT_NAME):
    """The names the driver derives from ``robot_name``, and the pose topic beside them.

    Returns
    -------
    dict
        ``joint_states`` and ``pose`` (topics), ``base_frame``, ``ee_frame`` and ``joints``
        (the seven joint names, A1 first).
    """
    if not isinstance(robot_name, str) or not _ROBOT_NAME.match(robot_name):
        raise ConfigError(f"parameter 'robot_name' must be a ROS name (a letter, then letters, "
                          f'digits or _), got {robot_name!r}')
    return {'joint_states': f'/{robot_name}/joint_states', 'pose': f'/{robot_name}/state/pose',
            'base_frame': f'{robot_name}_link_0', 'ee_frame': f'{robot_name}_link_ee',
            'joints': tuple(f'{robot_name}_A{i}' for i in range(1, 8))}


POSE_FIELDS = ('x', 'y', 'z', 'qx', 'qy', 'qz', 'qw')
TWIST_FIELDS = ('vx', 'vy', 'vz', 'wx', 'wy', 'wz')
DEFAULT_STATE = ('x', 'y')
DEFAULT_ACTION = ('vx', 'vy')


def position_fields(dims):
    """The state and action fields of a point moving along the first ``dims`` axes of the base
    frame: ``(('x', 'y'), ('vx', 'vy'))`` for a planar task (the defaults), with ``'z'`` and
    ``'vz'`` for a 3-D one."""
    if dims not in (2, 3):
        raise ConfigError(f'position_fields: expected 2 or 3 dimensions, got {dims!r}')
    return POSE_FIELDS[:dims], TWIST_FIELDS[:dims]


#: The tool pointing down, as ``lbr_link_ee`` in ``lbr_link_0`` (qx, qy, qz, qw): 180 degrees
#: about y, so z points down and x along -x.  It is the orientation the arm reaches from its zero
#: configuration by bending A2, A4 and A6 only, what the simulated arm holds and what ``ee_pose``
#: measures there; offline bags write it too.
TOOL_DOWN_QUAT = (0.0, 1.0, 0.0, 0.0)

MAX_GAP_S = 0.5

STORAGES = ('mcap', 'sqlite3')
STORAGE_SUFFIXES = {'mcap': '.mcap', 'sqlite3': '.db3'}
DEFAULT_STORAGE = 'mcap'

CURATED_KEY = 'umanip_ros.curated'
ONE_DEMONSTRATION_KEY = 'umanip_ros.one_demonstration'

#: The distribution written into a bag's metadata, as rosbag2 writes its ``ROS_DISTRO``.
ROS_DISTRO = 'jazzy'


def qos_profile(reliability, depth, durability='volatile', history='keep_last'):
    """One offered QoS profile as rosbag2 (metadata version 9) writes it in ``metadata.yaml``.

    Deadline, lifespan and liveliness lease are rclpy's defaults (infinite), liveliness automatic.
    """
    infinite = {'sec': 9223372036, 'nsec': 854775807}
    return {'history': history, 'depth': int(depth), 'reliability': reliability,
            'durability': durability, 'deadline': dict(infinite), 'lifespan': dict(infinite),
            'liveliness': 'automatic', 'liveliness_lease_duration': dict(infinite),
            'avoid_ros_namespace_conventions': False}


#: The QoS our own publishers offer on the schema's topics (the relay's commands: reliable,
#: depth 1, like the FRI driver's subscription; ``ee_pose``: rclpy's sensor-data profile).
#: Written into bags recorded where no publisher could be asked (offline bags).
OFFERED_QOS = {COMMAND_TOPIC: [qos_profile('reliable', 1)],
               POSE_TOPIC: [qos_profile('best_effort', 5)]}


#: The topics a recording holds its samples on, name -> (default, meaning): the options of
#: ``umanip curate`` and the parameters of the curator node (:class:`BagSource`'s fields).
SOURCE_TOPICS = {
    'command_topic': (COMMAND_TOPIC, 'Twist or TwistStamped commands'),
    'pose_topic': (POSE_TOPIC, f'PoseStamped poses of {EE_FRAME}'),
    'joint_topic': (JOINT_STATE_TOPIC, 'JointState of the arm: the poses by forward kinematics '
                                       'where a bag has none'),
}


@dataclass(frozen=True)
class BagSource:
    """Where the samples of a bag are: the topics, and how to get poses from joint states.

    Attributes
    ----------
    command_topic : str
        The action: ``COMMAND_TYPES`` messages.
    pose_topic : str
        The state: ``PoseStamped`` of ``EE_FRAME`` in ``pose_frame``.
    joint_topic : str
        ``JointState`` messages, read only when the bag has no ``pose_topic`` and
        ``kinematics`` is given (a recording with only the driver and the space mouse running).
    joint_names : tuple of str
        The joints ``kinematics`` takes, in its order.
    kinematics : callable or None
        ``kinematics(q)``: joint positions (M, n) -> poses (M, 7) in ``POSE_FIELDS`` order, in
        ``pose_frame``.
    pose_frame : str or None
        Expected ``header.frame_id`` of every pose; None accepts any.
    """

    command_topic: str = COMMAND_TOPIC
    pose_topic: str = POSE_TOPIC
    joint_topic: str = JOINT_STATE_TOPIC
    joint_names: tuple = ()
    kinematics: object = None
    pose_frame: object = POSE_FRAME

    def topics(self):
        """The topic names, for a report."""
        return {'command_topic': self.command_topic, 'pose_topic': self.pose_topic,
                'joint_topic': self.joint_topic}


@functools.cache
def typestore():
    """The ROS 2 Jazzy typestore, built once (building it takes a noticeable moment)."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def bag_name(bag):
    """The name of a bag: its directory's, or a single storage file's without the suffix."""
    name = PurePath(bag).name
    for suffix in STORAGE_SUFFIXES.values():
        if name.endswith(suffix):
            return name[:-len(suffix)]
    return name


def storage_plugin(storage):
    """The rosbags storage plugin of a storage name (``'mcap'`` or ``'sqlite3'``)."""
    from rosbags.rosbag2 import StoragePlugin
    if not isinstance(storage, str) or storage not in STORAGES:
        raise ConfigError(f'storage: expected one of {sorted(STORAGES)}, got {storage!r}')
    return {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}[storage]


def field_columns(names, allowed, what):
    """Column indices of ``names`` among ``allowed`` (``POSE_FIELDS`` or ``TWIST_FIELDS``).

    Parameters
    ----------
    names : sequence of str
        The selected fields, at least one, no repeats, in the order the columns should have.
    allowed : tuple of str
        The field names of the message.
    what : str
        The parameter name, for the error message (e.g. ``'state_names'``).

    Returns
    -------
    names : tuple of str
    columns : list of int
    """
    if isinstance(names, str):
        names = (names,)
    names = tuple(names)
    unknown = [n for n in names if n not in allowed]
    if not names or unknown or len(set(names)) != len(names):
        raise ConfigError(f'{what}: expected one or more distinct names out of {allowed}, '
                          f'got {names}')
    return names, [allowed.index(n) for n in names]
