"""A headless pybullet world of the iiwa 7 above a table with obstacles, under twist control.

It stands in for the real robot behind the lbr_fri_ros2_stack driver and behaves like it by
default: the twist controller's arithmetic (:class:`.control.TwistController`: the twist read in
the flange's frame, the driver's damped pseudo-inverse, nothing clamped or held) per control
cycle, and after ``command_timeout`` s of sim time without a command the current driver's zero
joint velocity (``timeout_action='zero'``) or the older driver's stopped controller
(``'stop'``: nothing moves until :meth:`IiwaWorld.restart_controller` or :meth:`IiwaWorld.reset`).
Kinder than the driver, each on request only: ``clamp`` (the speed limits applied),
``hold_plane`` (the simulator holds the height and the tool orientation), ``posture_gain``
(the elbow pulled towards its rest posture).  Joint position and velocity limits are respected,
as the arm's own controller does.  The joint steps drive pybullet's position motors; physics
runs at ``time_step`` (5 ms) and control at ``control_period`` (10 ms, the FRI driver's
100 Hz).  Every contact of the arm with the table or an obstacle during a control cycle is
recorded.  The arm carries a thin stylus below the flange (``tool_stylus`` in the URDF) and
obstacles stand on the table up to just below the flange, so only the stylus can touch them: the
arm passes over them, and the end effector is the near point the scenarios are drawn for
(stylus radius 1 cm, inside the evaluation's clearance).  The same commands give the same
trajectory, and several simulators can live in one process (each has its own pybullet client).
"""

from dataclasses import dataclass
import threading

import numpy as np
import pybullet

from umanip_ros.core import checks
from umanip_ros.core.data.schema import BASE_FRAME, EE_FRAME
from umanip_ros.core.errors import ConfigError, DataError, UmanipError
from umanip_ros.core.robot import iiwa7
from umanip_ros.core.robot.control import (
    clamp_twist, DRIVER_DAMPING, TIMEOUT_ACTIONS, TwistController)
from umanip_ros.core.task.scenario import load_scenario

# Geometry of the world around the plane (m).  The stylus hangs STYLUS_LENGTH below the flange;
# the table top lies TABLE_GAP below the flange's plane, obstacles rise from it to OBSTACLE_TOP
# below the plane: the stylus reaches into them, the flange and the arm pass above them.
STYLUS_LENGTH = 0.08
STYLUS_RADIUS = 0.01
TABLE_GAP = 0.10
OBSTACLE_TOP = 0.02
# The table's extent in x and y; its near edge stays clear of the upper arm, which dips below
# the table top near the base when the plane lies higher than the shoulder (A2, 0.34 m).
TABLE_X = (0.3, 1.0)
TABLE_Y = (-0.6, 0.6)
TABLE_THICKNESS = 0.05
DEFAULT_XY = (0.55, 0.0)
# pybullet's position motors (dimensionless, per physics step); high enough to hold the ramp to
# a fraction of a millimetre against gravity.
MOTOR_POSITION_GAINS = [1.0] * iiwa7.N_JOINTS
MOTOR_VELOCITY_GAINS = [1.0] * iiwa7.N_JOINTS
# pybullet reports contact points a little before touching; closer than this counts as touching.
CONTACT_DISTANCE = 1e-3
# The physics step (s): a control period is a whole number of them.  Two per 10 ms period keep
# the stylus's contacts (where it first touches, how deep it goes) as shorter steps do, at half
# the CPU time of 2 ms steps, and stepping is most of what the simulator does.
TIME_STEP = 0.005


@dataclass(frozen=True)
class BoxObstacle:
    """An axis-aligned box standing on the table; ``center`` and ``half_extent`` (x, y) in m."""

    center: tuple
    half_extent: tuple


@dataclass(frozen=True)
class CylinderObstacle:
    """An upright cylinder standing on the table; ``center`` (x, y) and ``radius`` in m."""

    center: tuple
    radius: float


@dataclass(frozen=True)
class Contact:
    """The arm touching something: which link, which body, where, how deep.

    ``body`` is ``'table'`` or ``'obstacle_<i>'`` (``i`` indexes the obstacles given to the
    simulator); ``position`` is on the arm, in ``lbr_link_0``; ``depth`` >= 0 in m.
    """

    link: str
    body: str
    position: tuple
    depth: float


def control_period(rate_hz, time_step=TIME_STEP):
    """The control period (s) of ``rate_hz``: a whole number of physics steps, or ConfigError."""
    rate_hz = checks.positive(rate_hz, 'rate_hz')
    if abs(round(1.0 / rate_hz / time_step) * time_step * rate_hz - 1.0) > 1e-9:
        checks.fail('rate_hz', f'a rate whose period is a whole number of {time_step * 1e3:g} ms '
                               'physics steps (e.g. 100, 50, 200)', rate_hz)
    return 1.0 / rate_hz


class ContactReports:
    """When to report the arm's contacts: whenever the touching (link, body) pairs change, and
    every ``period`` s of sim time besides, so that a late subscriber learns the state."""

    def __init__(self, period):
        self.period = checks.positive(period, 'contact_period')
        self._pairs = None
        self._last = -np.inf

    def due(self, contacts, t):
        """Whether the contacts seen at sim time ``t`` (s) are to be reported now."""
        pairs = sorted((c.link, c.body) for c in contacts)
        if pairs != self._pairs or t - self._last >= self.period - 1e-9:
            self._pairs, self._last = pairs, t
            return True
        return False


def obstacles_from_scenario(scenario):
    """The obstacles of a :class:`umanip_ros.core.task.scenario.Scenario` in metres.

    Boxes stay boxes and circles become upright cylinders; the order is the scenario's, so
    ``obstacle_<i>`` in a :class:`Contact` is the scenario's ``obstacles[i]``.  A 3-D scenario
    is refused with a :class:`ConfigError`: the world holds the flange on the plane.
    """
    scenario.require_planar('the simulator (IiwaWorld, iiwa_sim)')
    result = []
    for i, ob in enumerate(scenario.obstacles):
        center = tuple(float(c) for c in scenario.to_plane(ob.center))
        if ob.type == 'box':
            half = tuple(float(h) * scenario.plane.scale for h in ob.half_extent)
            result.append(BoxObstacle(center, half))
        elif ob.type == 'circle':
            result.append(CylinderObstacle(center, float(ob.radius) * scenario.plane.scale))
        else:
            raise ConfigError(f'{scenario.source}: obstacles[{i}].type: expected box or circle, '
                              f'got {ob.type!r}')
    return result


class IiwaWorld:
    """The iiwa 7 in a headless pybullet world, driven by twists.

    Parameters
    ----------
    obstacles : sequence of BoxObstacle / CylinderObstacle
        In metres, standing on the table.
    plane_height : float
        z (m) of the flange's plane.
    start_xy : (2,) array_like
        Where the flange starts, in the plane (m); see :meth:`reset`.
    time_step : float
        Physics step (s), :data:`TIME_STEP` by default.
    control_period : float
        Control cycle (s); a whole number of physics steps.  One :meth:`step` is one cycle.
    max_linear, max_angular : float
        Norm limits (m/s, rad/s) of the commanded twist, applied only with ``clamp``: the
        driver declares them but does not apply them.
    command_timeout : float
        s of sim time after a command's stamp at which ``timeout_action`` happens.
    twist_in_tip_frame : bool
        The driver's ``inv_jac_ctrl.twist_in_tip_frame`` (true: the current driver).
    damping : float
        The driver's ``inv_jac_ctrl.damping``.
    timeout_action : str
        ``'zero'`` (current driver) or ``'stop'`` (older drivers), see the module.
    clamp, hold_plane : bool
        Kinder than the driver: clamp the commanded twist; hold the plane's height and the tool
        pointing down, tracking only vx, vy (:class:`.control.TwistController`).
    posture_gain : float
        Kinder than the driver when > 0: 1/s of the null-space pull to the rest posture.
    gravity : bool
    table_x, table_y : (2,) float
        The table's extent (m); its top lies ``TABLE_GAP`` below the plane.
    """

    def __init__(self, obstacles=(), plane_height=0.30, start_xy=DEFAULT_XY, time_step=TIME_STEP,
                 control_period=0.01, max_linear=0.1, max_angular=0.1, command_timeout=0.2,
                 twist_in_tip_frame=True, damping=DRIVER_DAMPING, timeout_action='zero',
                 clamp=False, hold_plane=False, posture_gain=0.0, gravity=True, table_x=TABLE_X,
                 table_y=TABLE_Y):
        substeps = control_period / time_step
        if time_step <= 0 or control_period <= 0 or abs(substeps - round(substeps)) > 1e-9:
            raise ConfigError(f'control_period ({control_period} s) must be a positive whole '
                              f'number of time_step ({time_step} s)')
        for name, value in (('max_linear', max_linear), ('max_angular', max_angular),
                            ('command_timeout', command_timeout)):
            checks.positive(value, name)
        self.obstacles = list(obstacles)
        self.plane_height = float(plane_height)
        self.time_step = float(time_step)
        self.control_period = float(control_period)
        self.substeps = int(round(substeps))
        self.max_linear = float(max_linear)
        self.max_angular = float(max_angular)
        self.command_timeout = float(command_timeout)
        self.timeout_action = checks.one_of(timeout_action, 'timeout_action', TIMEOUT_ACTIONS)
        self.clamp = bool(clamp)
        self.controller = TwistController(
            control_period=self.control_period, twist_in_tip_frame=twist_in_tip_frame,
            damping=damping, plane_height=self.plane_height if hold_plane else None,
            posture_gain=posture_gain)
        self._holds = hold_plane or posture_gain > 0
        #: The controller is running; false once ``timeout_action='stop'`` has stopped it.
        self.controller_active = True
        self._steps = 0
        self._twist = np.zeros(6)
        self._stamp = -np.inf
        self._contacts = []
        self._q = self._dq = None
        self._client = pybullet.connect(pybullet.DIRECT)
        try:
            self._build(gravity, table_x, table_y)
            self.reset(start_xy)
        except Exception:
            self.close()
            raise

    @classmethod
    def from_scenario(cls, scenario, **kwargs):
        """A simulator for a scenario (a :class:`Scenario`, or a name or path to load).

        Its obstacles, plane height and start (the start region's centre) come from the
        scenario; ``kwargs`` go to the constructor.
        """
        if not hasattr(scenario, 'obstacles'):
            scenario = load_scenario(scenario)
        kwargs.setdefault('start_xy', scenario.start_center_m)
        return cls(obstacles=obstacles_from_scenario(scenario), plane_height=scenario.height,
                   **kwargs)

    # -- the world ---------------------------------------------------------------------------
    def _call(self, fn, *args, **kwargs):
        return fn(*args, physicsClientId=self._client, **kwargs)

    def _build(self, gravity, table_x, table_y):
        self._call(pybullet.setTimeStep, self.time_step)
        self._call(pybullet.setGravity, 0.0, 0.0, -9.81 if gravity else 0.0)
        # Contact pairs in a fixed order, so that a rerun reproduces a trajectory bit for bit.
        self._call(pybullet.setPhysicsEngineParameter, deterministicOverlappingPairs=1)
        path = iiwa7.urdf_path()
        if not path.is_file():
            raise ConfigError(f'robot model {path} does not exist; expected iiwa7.urdf in the '
                              f'share folder (set UMANIP_SHARE_DIR)')
        self.robot = self._call(pybullet.loadURDF, str(path), useFixedBase=True)
        joints, links = {}, {-1: BASE_FRAME}
        for j in range(self._call(pybullet.getNumJoints, self.robot)):
            info = self._call(pybullet.getJointInfo, self.robot, j)
            joints[info[1].decode()] = j
            links[j] = info[12].decode()
        index = {name: j for j, name in links.items()}
        missing = [n for n in iiwa7.JOINT_NAMES if n not in joints]
        if EE_FRAME not in index:
            missing.append(EE_FRAME)
        if missing:
            raise ConfigError(f'robot model {path}: missing joints or links {missing}')
        self._joints = [joints[n] for n in iiwa7.JOINT_NAMES]
        self._forces = iiwa7.EFFORT_LIMITS.tolist()
        self._ee = index[EE_FRAME]
        self._link_names = links
        self._bodies = {}
        top = self.plane_height - TABLE_GAP
        half = [(table_x[1] - table_x[0]) / 2, (table_y[1] - table_y[0]) / 2,
                TABLE_THICKNESS / 2]
        center = [(table_x[0] + table_x[1]) / 2, (table_y[0] + table_y[1]) / 2,
                  top - TABLE_THICKNESS / 2]
        shape = self._call(pybullet.createCollisionShape, pybullet.GEOM_BOX, halfExtents=half)
        self.table = self._call(pybullet.createMultiBody, 0, shape, -1, center)
        self._bodies[self.table] = 'table'
        height = TABLE_GAP - OBSTACLE_TOP
        for i, ob in enumerate(self.obstacles):
            if isinstance(ob, BoxObstacle):
                shape = self._call(pybullet.createCollisionShape, pybullet.GEOM_BOX,
                                   halfExtents=[ob.half_extent[0], ob.half_extent[1], height / 2])
            elif isinstance(ob, CylinderObstacle):
                shape = self._call(pybullet.createCollisionShape, pybullet.GEOM_CYLINDER,
                                   radius=ob.radius, height=height)
            else:
                raise ConfigError(f'obstacles[{i}]: expected a BoxObstacle or CylinderObstacle, '
                                  f'got {ob!r}')
            body = self._call(pybullet.createMultiBody, 0, shape, -1,
                              [ob.center[0], ob.center[1], top + height / 2])
            self._bodies[body] = f'obstacle_{i}'

    def close(self):
        """Disconnect from pybullet; the simulator cannot be used afterwards."""
        if self._client is not None and self._call(pybullet.isConnected):
            pybullet.disconnect(physicsClientId=self._client)
        self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- commands ----------------------------------------------------------------------------
    @property
    def time(self):
        """Sim time in s (whole physics steps since construction; :meth:`reset` keeps it)."""
        return self._steps * self.time_step

    def set_twist(self, twist, t=None):
        """Command a twist ``(vx, vy, vz, wx, wy, wz)`` (m/s, rad/s), in the driver's frame.

        ``t`` is the command's stamp in sim seconds (default: now); the command holds until
        ``command_timeout`` after it.  Clamped to ``max_linear`` / ``max_angular`` only with
        ``clamp``; ignored while the controller is stopped.
        """
        v = np.asarray(twist, dtype=np.float64)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise DataError(f'twist: expected 6 finite numbers (vx vy vz wx wy wz), got {twist!r}')
        if not self.controller_active:
            return
        self._twist = clamp_twist(v, self.max_linear, self.max_angular) if self.clamp else v
        self._stamp = self.time if t is None else float(t)

    def commanded_twist(self):
        """The twist in force now: the last command, or zero once it has timed out (and with
        ``timeout_action='stop'`` the controller stops: zero until it is restarted)."""
        if self.time - self._stamp > self.command_timeout + 1e-9:
            if self.timeout_action == 'stop' and np.isfinite(self._stamp):
                self.controller_active = False
            self._twist, self._stamp = np.zeros(6), -np.inf
        return self._twist.copy()

    def restart_controller(self):
        """Start a stopped controller again (what ``ros2 control switch_controllers`` does on
        the real driver); it waits for a command, as at start-up."""
        self.controller_active = True
        self._twist, self._stamp = np.zeros(6), -np.inf

    def step(self, n=1):
        """Advance ``n`` control periods: one controller update and its physics steps each.

        :meth:`contacts` then holds every contact made during these ``n`` periods.
        """
        self._contacts = []
        # pybullet called directly, its arguments as lists made once: this loop is most of the
        # simulator's time.
        client, robot, joints, forces = self._client, self.robot, self._joints, self._forces
        for _ in range(int(n)):
            q = self._q
            twist = self.commanded_twist()
            # A zero twist is zero joint velocity for the driver: no kinematics needed.
            dq = (self.controller.joint_velocity(q, twist) if twist.any() or self._holds
                  else np.zeros(len(q)))
            velocities = dq.tolist()
            for k in range(self.substeps):
                # The position target moves along the cycle's ramp from the measured q, so the
                # motors follow the joint step without a staircase or a lead.
                pybullet.setJointMotorControlArray(
                    robot, joints, pybullet.POSITION_CONTROL,
                    targetPositions=(q + dq * (k * self.time_step)).tolist(),
                    targetVelocities=velocities, forces=forces,
                    positionGains=MOTOR_POSITION_GAINS, velocityGains=MOTOR_VELOCITY_GAINS,
                    physicsClientId=client)
                pybullet.stepSimulation(physicsClientId=client)
                self._steps += 1
                self._record_contacts()
            self._read_joint_state()

    def reset(self, xy):
        """Put the flange at plane point ``xy`` (m) with the tool down, at rest; clear commands
        and restart a stopped controller.

        Raises :class:`ConfigError` if the point is out of reach.
        """
        q = iiwa7.inverse_kinematics_plane(np.asarray(xy, dtype=np.float64),
                                           self.plane_height)
        for j, qj in zip(self._joints, q):
            self._call(pybullet.resetJointState, self.robot, j, float(qj), 0.0)
        self._call(pybullet.setJointMotorControlArray, self.robot, self._joints,
                   pybullet.POSITION_CONTROL, targetPositions=q,
                   targetVelocities=np.zeros(iiwa7.N_JOINTS), forces=iiwa7.EFFORT_LIMITS)
        self._read_joint_state()
        self.restart_controller()
        self._contacts = []
        self._call(pybullet.performCollisionDetection)
        self._record_contacts()

    # -- state -------------------------------------------------------------------------------
    def _read_joint_state(self):
        # Once per cycle: the controller, the node and the tests all read this one.
        states = self._call(pybullet.getJointStates, self.robot, self._joints)
        self._q = np.array([s[0] for s in states])
        self._dq = np.array([s[1] for s in states])

    def joint_positions(self):
        """(7,) rad, joints ``lbr_A1`` .. ``lbr_A7``."""
        return self._q.copy()

    def joint_velocities(self):
        """(7,) rad/s."""
        return self._dq.copy()

    def ee_pose(self):
        """Position (3,) in m and quaternion (x, y, z, w) of ``lbr_link_ee`` in ``lbr_link_0``."""
        s = self._call(pybullet.getLinkState, self.robot, self._ee, computeForwardKinematics=True)
        return np.array(s[4]), np.array(s[5])

    def ee_velocity(self):
        """Linear (3,) m/s and angular (3,) rad/s velocity of ``lbr_link_ee``."""
        s = self._call(pybullet.getLinkState, self.robot, self._ee, computeLinkVelocity=True,
                       computeForwardKinematics=True)
        return np.array(s[6]), np.array(s[7])

    def _record_contacts(self):
        for c in self._call(pybullet.getContactPoints, bodyA=self.robot):
            if c[8] > CONTACT_DISTANCE or c[2] not in self._bodies:
                continue
            contact = Contact(link=self._link_names.get(c[3], str(c[3])),
                              body=self._bodies[c[2]], position=tuple(c[5]),
                              depth=max(0.0, -float(c[8])))
            if all((k.link, k.body) != (contact.link, contact.body) for k in self._contacts):
                self._contacts.append(contact)

    def contacts(self):
        """Contacts of the arm with the table or an obstacle during the last :meth:`step`.

        One :class:`Contact` per (link, body) pair, the first point seen.
        """
        return list(self._contacts)

    def in_contact(self, bodies=None):
        """Whether the arm touched anything (or one of ``bodies``, e.g. ``{'table'}``)."""
        return any(bodies is None or c.body in bodies for c in self._contacts)


#: The ``iiwa_sim`` node's parameters but ``start_xy``, name -> (default, meaning).  The defaults
#: are the driver's behaviour.
SIM_PARAMETERS = {
    'scenario': ('one_obstacle', 'scenario name (config/scenarios) or path'),
    'rate_hz': (100.0, 'control and joint-state rate (Hz)'),
    'twist_in_tip_frame': (True, "the driver's: twist read in lbr_link_ee, else lbr_link_0"),
    'damping': (DRIVER_DAMPING, "the driver's damping of its pseudo-inverse"),
    'command_timeout': (0.2, 's without a command until timeout_action'),
    'timeout_action': ('zero', 'zero (current driver) or stop (older: until restarted)'),
    'max_linear': (0.1, 'linear speed limit (m/s), applied only with clamp'),
    'max_angular': (0.1, 'angular speed limit (rad/s), applied only with clamp'),
    'reset_random': (False, '~/reset draws the start from the start region'),
    'seed': (0, 'seed of the reset_random draws'),
    'real_time_factor': (1.0, 'sim time / wall time with publish_clock; <= 0: unpaced'),
    'publish_clock': (False, 'own the time: step in a thread, publish /clock'),
    'contact_period': (1.0, 's between repeated contact reports'),
    # Kinder than the driver, off by default.
    'clamp': (False, 'clamp the twist to max_linear / max_angular'),
    'hold_plane': (False, 'hold the height and the tool orientation, track only vx, vy'),
    'posture_gain': (0.0, '1/s of a pull of the elbow to its rest posture; 0: none'),
}

#: The ``iiwa_sim`` parameters that are :class:`IiwaWorld` options of the same name.
WORLD_OPTIONS = ('twist_in_tip_frame', 'damping', 'command_timeout', 'timeout_action',
                 'max_linear', 'max_angular', 'clamp', 'hold_plane', 'posture_gain')


def world_options(params):
    """The :class:`IiwaWorld` options among the node's parameter values ``params``."""
    return {name: params[name] for name in WORLD_OPTIONS}


class SharedWorld:
    """An :class:`IiwaWorld` of a scenario, stepped by one thread, commanded and reset by others.

    Every call holds :attr:`lock`; :meth:`step` also says whether its contacts are due for a
    report (:class:`ContactReports`).

    Parameters
    ----------
    world : IiwaWorld
    scenario : Scenario
        Where the start points lie (see :meth:`reset`).
    contact_period : float
        s of sim time between repeated contact reports.
    seed : int
        Seed of the start points drawn from the start region.
    """

    def __init__(self, world, scenario, contact_period=1.0, seed=0):
        self.world = world
        self.scenario = scenario
        self.lock = threading.Lock()
        self._reports = ContactReports(contact_period)
        self._rng = np.random.default_rng(seed)

    @classmethod
    def start(cls, make_world, scenario, start_xy=None, contact_period=1.0, seed=0, **options):
        """The shared world of ``scenario`` (a name, path or :class:`Scenario`), built by
        ``make_world(scenario, **options)`` (e.g. :meth:`IiwaWorld.from_scenario`) and reset
        to ``start_xy`` (see :meth:`reset`); returns it and where the flange is (3,).

        An unreachable ``start_xy`` closes the world and raises :class:`ConfigError`.
        """
        if not hasattr(scenario, 'obstacles'):
            scenario = load_scenario(scenario)
        shared = cls(make_world(scenario, **options), scenario, contact_period, seed)
        try:
            return shared, shared.reset(start_xy)[1]
        except ConfigError as err:
            shared.close()
            raise ConfigError(f'start_xy: {err}') from err

    def describe(self):
        """One line: how the simulated driver behaves (for the node's start-up log)."""
        w, c = self.world, self.world.controller
        kinder = [name for name, on in (('clamp', w.clamp), ('hold_plane', c.plane_height
                                        is not None), ('posture_gain', c.posture_gain > 0)) if on]
        return (f'twist in {EE_FRAME if c.twist_in_tip_frame else BASE_FRAME}, damping '
                f'{c.damping:g}, on timeout {w.timeout_action}; kinder than the driver: '
                f'{", ".join(kinder) or "nothing"}')

    def restart_controller(self):
        """See :meth:`IiwaWorld.restart_controller`."""
        with self.lock:
            self.world.restart_controller()

    def command(self, twist):
        """Command a twist now (see :meth:`IiwaWorld.set_twist`)."""
        with self.lock:
            self.world.set_twist(twist)

    def reset(self, xy=None, random=False):
        """Put the flange at rest at a start point: one drawn from the start region (``random``),
        else ``xy``, else the region's centre (:meth:`Scenario.start_point`).

        Returns the start point (2,) and where the flange is (3,); raises :class:`ConfigError`
        for a malformed or unreachable point.
        """
        xy = self.scenario.start_point(xy, self._rng if random else None)
        with self.lock:
            self.world.reset(xy)
            return xy, self.world.ee_pose()[0]

    def reset_reply(self, xy=None, random=False):
        """:meth:`reset` as a service's ``(success, message)``."""
        try:
            xy, reached = self.reset(xy, random)
        except UmanipError as err:
            return False, f'reset failed: {err}'
        return True, f'reset to [{xy[0]:.4f}, {xy[1]:.4f}]: flange at {np.round(reached, 4)} m'

    def step(self):
        """One control period; returns ``(time, q, dq, contacts, stopped)``, contacts None
        unless due, ``stopped`` true when the controller stopped on a timeout in this period."""
        with self.lock:
            active = self.world.controller_active
            self.world.step()
            q, dq = self.world.joint_positions(), self.world.joint_velocities()
            t, contacts = self.world.time, self.world.contacts()
            stopped = active and not self.world.controller_active
        return t, q, dq, contacts if self._reports.due(contacts, t) else None, stopped

    @property
    def time(self):
        return self.world.time

    def close(self):
        with self.lock:
            self.world.close()
