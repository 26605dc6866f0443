"""A seeded scripted teacher that demonstrates a scenario inconsistently, as a human would.

The paper's demonstrations came from a person with a space mouse who passed each obstacle on
whichever side they liked.  :class:`ScriptedTeacher` reproduces that: for each demonstration it
picks one of the scenario's equally valid routes by their weights, then steers closed loop on the
measured position toward the route's waypoints and the goal at the teacher's speed, with smooth
Ornstein-Uhlenbeck wobble on heading and speed, slowing down near the goal and stopping in it.
It works in metres and m/s on one position at a time, so a ROS node can drive a robot with it;
:func:`generate_demonstrations` rolls it out on a point mass to make a data set without a robot.

In a 3-D scenario (:attr:`Scenario.dims` 3) the state is (x, y, z) and the command (vx, vy, vz),
and the heading wobble becomes a small random rotation of the direction of travel: a rotation
vector whose three components are Ornstein-Uhlenbeck processes with the planar heading's std
and time constant.  The planar wobble is the special case of a rotation about z.  The part of
the rotation along the direction of travel only spins the command about itself, so the
deviation has two degrees of freedom of that std each, the same whichever way the teacher
moves: a hand wobbling sideways and up and down alike.  Noise on azimuth and elevation would
instead wobble a vertical leg (lifting straight up) not at all sideways and jump when the
direction passes the vertical, where the azimuth is undefined.
"""

import math
from dataclasses import dataclass

import numpy as np

from umanip_ros.core import checks
from umanip_ros.core.data.dataset import Dataset
from umanip_ros.core.data.schema import position_fields
from umanip_ros.core.errors import ConfigError, DataError, UmanipError

# Separate random streams, so that the route plan, each demonstration and the evaluator's start
# points never share draws even when their seeds coincide.
STREAM_PLAN = 0x706C616E
STREAM_DEMO = 0x64656D6F

# Within this many goal radii the teacher eases off, like an operator homing in on a target,
# but never below this fraction of its speed so that it does arrive.
SLOW_RADII = 2.0
MIN_SLOW_FRACTION = 0.25
SPEED_FACTOR_RANGE = (0.5, 1.5)
LOOKAHEAD_M = 0.04


@dataclass
class Demonstration:
    """One teacher rollout, sampled at the teacher's rate.

    Attributes
    ----------
    times_s : (T,) float64
        Time of each command since the start of the demonstration.
    positions : (T, dims) float64
        End-effector (x, y), in a 3-D scenario (x, y, z), in metres when the command was issued
        (the state).
    velocities : (T, dims) float64
        The commanded (vx, vy) or (vx, vy, vz) in m/s (the action).  The last one is zero: the
        teacher is in the goal and lets go.
    route : str
        Name of the route the teacher chose.
    start : (dims,) float64
        The start position in metres.
    """

    times_s: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    route: str
    start: np.ndarray

    def __len__(self):
        return len(self.times_s)


class ScriptedTeacher:
    """Closed-loop scripted teacher for one scenario.

    Parameters
    ----------
    scenario : Scenario
    seed : int, optional
        Defaults to ``scenario.teacher.seed``.  Route choices, start points and wobble are
        deterministic per ``(seed, index)``.
    noise : float, optional
        Overrides ``scenario.teacher.noise`` (0 gives a perfectly smooth teacher).
    n_demonstrations : int, optional
        Size of the blocks the route plan is drawn in (default ``scenario.demonstrations``):
        every block of that many consecutive indices contains at least two routes when the
        scenario has two or more, so a recorded data set is really inconsistent.

    Use ``begin(index)`` at the start of each demonstration, then ``command(position, dt)`` at
    every control step until ``done``.
    """

    def __init__(self, scenario, seed=None, noise=None, n_demonstrations=None):
        cfg = scenario.teacher
        self.scenario = scenario
        self.seed = checks.integer(cfg.seed if seed is None else seed, 'seed', low=0)
        self.noise = checks.non_negative(cfg.noise if noise is None else noise, 'noise')
        self.n_demonstrations = int(n_demonstrations or scenario.demonstrations)
        self._speed = cfg.speed
        self._tolerance = cfg.waypoint_tolerance
        self._correlation = cfg.noise_correlation_s
        self._dt = 1.0 / cfg.rate_hz
        self._dims = scenario.dims
        self._goal = tuple(scenario.goal_center_m)
        self._goal_radius = scenario.goal_radius_m
        self._plans = {}
        self._route = None
        self._done = False

    # -- choices -------------------------------------------------------------------------------
    def route_plan(self, block=0):
        """Route names for demonstrations ``block * n .. (block + 1) * n - 1``.

        With ``teacher.route_choice: quota`` (the default) each route gets its share of the
        block by weight (largest remainder, ties drawn at random), in a random order: a 50/50
        scenario with 10 demonstrations is 5 and 5, so an experiment does not hinge on the
        seed's luck.  With ``random`` every demonstration draws its route by the weights.
        Either way, while the scenario offers several routes, a block never holds only one
        (the quota gives the next route one demonstration; a random draw of a single route is
        drawn again, deterministically), so the data set really is inconsistent.
        """
        if block not in self._plans:
            names = self.scenario.route_names
            w = np.array([r.weight for r in self.scenario.routes])
            w = w / w.sum()
            n = self.n_demonstrations
            need = min(2, len(names), n)
            rng = np.random.default_rng([self.seed, block, STREAM_PLAN])
            if self.scenario.teacher.route_choice == 'quota':
                picks = rng.permutation(np.repeat(np.arange(len(w)), _quota(n, w, rng, need)))
            else:
                for _ in range(1000):
                    picks = rng.choice(len(w), size=n, p=w)
                    if len(set(picks.tolist())) >= need:
                        break
                else:
                    # Weights so uneven that chance hardly ever mixes routes: take the quota.
                    picks = rng.permutation(np.repeat(np.arange(len(w)), _quota(n, w, rng, need)))
            self._plans[block] = [names[i] for i in picks]
        return list(self._plans[block])

    def begin(self, index, route=None, start=None):
        """Start demonstration ``index``; returns ``(start_m, route_name)``.

        ``route`` forces a route (by name) and ``start`` a start point (metres); by default both
        come from the plan and the start region.
        """
        index = checks.integer(index, 'index', low=0)
        rng = np.random.default_rng([self.seed, index, STREAM_DEMO])
        drawn_start = self.scenario.sample_starts(1, rng)[0]
        if route is None:
            route = self.route_plan(index // self.n_demonstrations)[
                index % self.n_demonstrations]
        self._targets = self.scenario.route_m(route)
        self._route = route
        self._start = drawn_start if start is None else np.asarray(start, dtype=np.float64)
        self._rng = rng
        # Begin from the wobble's stationary distribution: every operator starts a bit off.
        self._turn_noise = self.noise * self._draw_turn()
        self._speed_noise = self.noise * rng.standard_normal()
        self._target = 0
        self._leg_origin = None
        self._done = False
        return self._start.copy(), route

    @property
    def done(self):
        """True once the teacher has reached the goal (it then commands zero)."""
        return self._done

    @property
    def route(self):
        """The route of the current demonstration."""
        return self._route

    @property
    def target_index(self):
        """Index of the waypoint being steered to (the goal is the last)."""
        return self._target

    # -- steering ------------------------------------------------------------------------------
    def command(self, position, dt=None):
        """The velocity command in m/s for the measured ``position`` in metres.

        Both have the scenario's dims: (x, y) -> (vx, vy), in 3-D (x, y, z) -> (vx, vy, vz).
        ``dt`` is the time since the last command (default: one period at ``rate_hz``); it sets
        how far the wobble moves, so the teacher behaves the same at any control rate.
        """
        if self._route is None:
            raise UmanipError('ScriptedTeacher.command: call begin(index) first')
        position = np.asarray(position, dtype=np.float64)
        if position.size != self._dims:
            raise DataError(f'ScriptedTeacher.command: expected a position of {self._dims} '
                            f'numbers (m) for scenario {self.scenario.name!r}, got shape '
                            f'{position.shape}')
        p = tuple(float(c) for c in position.reshape(self._dims))
        dt = self._dt if dt is None else float(dt)
        if self._done:
            return np.zeros(self._dims)
        goal_dist = math.hypot(*_minus(self._goal, p))
        if goal_dist <= self._goal_radius:
            self._done = True
            return np.zeros(self._dims)
        if self._leg_origin is None:
            self._leg_origin = p
        last = len(self._targets) - 1
        while self._target < last:
            t = tuple(self._targets[self._target])
            # Past the waypoint along the leg counts as reached: no looping back for it.
            passed = _dot(_minus(p, t), _minus(t, self._leg_origin)) > 0.0
            if math.hypot(*_minus(t, p)) > self._tolerance and not passed:
                break
            self._leg_origin = t
            self._target += 1
        aim = self._aim(p, tuple(self._targets[self._target]))

        a = math.exp(-dt / self._correlation) if self._correlation > 0 else 0.0
        kick = self.noise * math.sqrt(1.0 - a * a)
        self._turn_noise = a * self._turn_noise + kick * self._draw_turn()
        self._speed_noise = a * self._speed_noise + kick * self._rng.standard_normal()

        speed = self._speed * min(max(1.0 + self._speed_noise, SPEED_FACTOR_RANGE[0]),
                                  SPEED_FACTOR_RANGE[1])
        if self._target == last:
            speed *= min(max(goal_dist / (SLOW_RADII * self._goal_radius), MIN_SLOW_FRACTION),
                         1.0)
        if self._dims == 2:
            heading = math.atan2(aim[1] - p[1], aim[0] - p[0]) + self._turn_noise
            return np.array([speed * math.cos(heading), speed * math.sin(heading)])
        return speed * _rotate(np.subtract(aim, p), self._turn_noise)

    def _draw_turn(self):
        # The heading wobble's innovation: an angle in the plane, a rotation vector in 3-D.
        return self._rng.standard_normal() if self._dims == 2 else self._rng.standard_normal(3)

    def _aim(self, p, t):
        # Pursue a point LOOKAHEAD_M ahead on the leg rather than the waypoint itself: an
        # operator follows the line they have in mind, so drift is pulled back onto the route.
        o = self._leg_origin
        leg = _minus(t, o)
        length = math.hypot(*leg)
        if length < 1e-9:
            return t
        along = _dot(_minus(p, o), leg) / length
        s = min(max(along, 0.0) + LOOKAHEAD_M, length) / length
        return tuple(oi + s * li for oi, li in zip(o, leg))


# Plain float arithmetic on coordinate tuples, term by term in axis order: the planar teacher's
# commands stay what they were when it was written for (x, y) alone.
def _minus(a, b):
    return tuple(ai - bi for ai, bi in zip(a, b))


def _dot(a, b):
    total = a[0] * b[0]
    for ai, bi in zip(a[1:], b[1:]):
        total += ai * bi
    return total


def _rotate(direction, rotation):
    """The unit vector along ``direction`` turned by the rotation vector ``rotation``
    (Rodrigues' formula)."""
    d = direction / np.linalg.norm(direction)
    angle = np.linalg.norm(rotation)
    if angle < 1e-12:
        return d
    k = rotation / angle
    return (d * math.cos(angle) + np.cross(k, d) * math.sin(angle)
            + k * np.dot(k, d) * (1.0 - math.cos(angle)))


def _quota(n, w, rng, need):
    """How many of ``n`` demonstrations each route gets: its share by weight, ``need`` routes
    at least."""
    share = n * w
    counts = np.floor(share).astype(int)
    order = np.lexsort((rng.random(len(w)), -(share - counts)))
    counts[order[:n - counts.sum()]] += 1
    while np.count_nonzero(counts) < need:
        counts[np.argmax(np.where(counts == 0, w, -1.0))] += 1
        counts[np.argmax(counts)] -= 1
    return counts


def generate_demonstrations(scenario, n=None, seed=None, noise=None):
    """Roll the scripted teacher out on a point mass at ``teacher.rate_hz``.

    Makes ``n`` demonstrations (default ``scenario.demonstrations``), index 0 .. n - 1, with
    the route plan drawn for a block of ``n``.

    Raises
    ------
    ConfigError
        If a demonstration does not reach the goal within ``evaluation.timeout_s`` or comes
        within ``evaluation.clearance`` of an obstacle: the scenario's routes need more room.
    """
    n = scenario.demonstrations if n is None else checks.integer(n, 'n')
    teacher = ScriptedTeacher(scenario, seed=seed, noise=noise, n_demonstrations=n)
    dt = 1.0 / scenario.teacher.rate_hz
    max_steps = int(math.ceil(scenario.evaluation.timeout_s / dt))
    demos = []
    for index in range(n):
        start, route = teacher.begin(index)
        p = start.copy()
        positions, velocities = [], []
        for _ in range(max_steps):
            v = teacher.command(p, dt)
            positions.append(p)
            velocities.append(v)
            if teacher.done:
                break
            p = p + v * dt
        if not teacher.done:
            raise ConfigError(f'{scenario.source}: the teacher did not reach the goal within '
                              f'evaluation.timeout_s = {scenario.evaluation.timeout_s} s in '
                              f'demonstration {index} (route {route!r})')
        positions = np.asarray(positions)
        hit = scenario.collides(positions)
        if hit.any():
            at = positions[np.argmax(hit)]
            raise ConfigError(f'{scenario.source}: routes ({route!r}): demonstration {index} came '
                              f'within evaluation.clearance = {scenario.evaluation.clearance} m '
                              f'of an obstacle at {at.round(3).tolist()} m; give the route '
                              'more room')
        demos.append(Demonstration(times_s=np.arange(len(positions)) * dt, positions=positions,
                                   velocities=np.asarray(velocities), route=route, start=start))
    return demos


def to_dataset(demonstrations, gap_s=1.0):
    """Stack demonstrations into a :class:`Dataset` (states = positions, actions = velocities).

    The state is ``('x', 'y')`` and the action ``('vx', 'vy')``, or ``('x', 'y', 'z')`` and
    ``('vx', 'vy', 'vz')`` for demonstrations of a 3-D scenario.  Stamps run on one clock, each
    demonstration ``gap_s`` after the previous one ended, as successive recordings in one
    session would.
    """
    if not demonstrations:
        raise UmanipError('to_dataset: no demonstrations')
    dims = {d.positions.shape[1] for d in demonstrations}
    if len(dims) != 1:
        raise DataError(f'to_dataset: demonstrations of {sorted(dims)} coordinates mixed; '
                        'expected those of one scenario')
    state_names, action_names = position_fields(dims.pop())
    stamps, offset = [], 0.0
    for d in demonstrations:
        stamps.append(np.round((d.times_s + offset) * 1e9).astype(np.int64))
        offset += float(d.times_s[-1]) + gap_s
    return Dataset(states=np.concatenate([d.positions for d in demonstrations]),
                   actions=np.concatenate([d.velocities for d in demonstrations]),
                   episodes=np.concatenate([np.full(len(d), k, dtype=np.int64)
                                            for k, d in enumerate(demonstrations)]),
                   stamps_ns=np.concatenate(stamps), state_names=state_names,
                   action_names=action_names, sources=['' for _ in demonstrations])
