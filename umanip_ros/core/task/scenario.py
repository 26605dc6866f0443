"""Obstacle-avoidance scenarios: the plane, the start and goal regions, the obstacles, the routes.

A scenario is one YAML file under ``config/scenarios/``; anyone can add one without code.  The
geometry is written in normalised plane coordinates (u, v), about [-1, 1] as in the paper's plots,
and the file says how they map onto the robot's plane in metres in ``lbr_link_0``::

    x = origin[0] + scale * u,   y = origin[1] + scale * v,   z = origin[2]  (tool pointing down)

A scenario is planar (2-D, the paper's) when its points are [u, v], and 3-D when they are
[u, v, w]: w is the normalised height above the plane, ``z = origin[2] + scale * w``, on the same
scale as u and v.  ``start.center``, ``start.half_extent``, ``goal.center`` and every waypoint
then have three coordinates (``start.center`` decides; any point of the other length is an
error naming its key).  Obstacles keep a footprint in (u, v) and may get a ``height`` (the top,
normalised, above the plane); without one an obstacle is a wall through every height, as in a
planar scenario, which has no heights at all.  In 3-D the start region is a box, the goal a ball,
and a point touches an obstacle inflated by a clearance c when it lies inside the footprint grown
by c and below height + c: the end effector carries an upright stylus, which touches a solid
standing on the table when it is beside its footprint and lower than its top.

Units: every length in the geometry sections (``start``, ``goal``, ``obstacles``, ``routes``) is
normalised; the ``teacher`` and ``evaluation`` sections describe behaviour on the robot and are in
SI units (metres, m/s, s, Hz).  Schema (keys marked * are required, the others default to the
values shown)::

    name: one_obstacle                   # defaults to the file name
    description: free text
    plane*: {origin: [0.48, 0.0, 0.55], scale: 0.2}     # metres, metres per normalised unit
    start*: {center: [0.9, 0.0], half_extent: [0.04, 0.12]}   # start region, a box
    goal*: {center: [-0.8, 0.0], radius: 0.08}              # goal region, a disc (3-D: a ball)
    obstacles:                           # default: none; center is [u, v] in 3-D too
      - {type: box, center: [0.1, 0.0], half_extent: [0.2, 0.25]}
      - {type: circle, center: [0.0, 0.5], radius: 0.1}
      - {type: box, center: [0.1, 0.0], half_extent: [0.2, 0.25], height: 0.15}   # 3-D only
    routes*:                             # the teacher's equally valid action choices
      - {name: left, weight: 0.5, waypoints: [[0.5, 0.5], [-0.3, 0.55]]}
      - {name: right, weight: 0.5, waypoints: [[0.5, -0.5], [-0.3, -0.55]]}
    teacher:
      speed: 0.05                # m/s, the teacher's cruising speed
      noise: 0.15                # std of the heading (rad; in 3-D of each axis of a rotation
                                 # of the direction) and of the relative speed wobble
      noise_correlation_s: 0.5   # how smooth the wobble is (Ornstein-Uhlenbeck time constant)
      rate_hz: 100.0             # command rate of the demonstrations
      waypoint_tolerance: 0.01   # m, how close the teacher gets before turning to the next
      route_choice: quota        # quota: routes get their share of the demonstrations by
                                 # weight, in random order; random: each draws by the weights
      seed: 0
    demonstrations: 10
    evaluation:
      trials: 20
      timeout_s: 40.0
      max_speed: 0.1             # m/s, commands are clamped to this norm
      clearance: 0.015           # m, obstacles are inflated by this much
      stall_window_s: 5.0        # a timeout is a stall if it barely moved during this window
      seed: 1

The goal centre is every route's last waypoint implicitly.  Loading checks the schema (unknown
keys included, to catch typos) and that the scenario is solvable: the goal region and the start
region keep ``evaluation.clearance`` from every obstacle, and every route -- from the centre and
each corner of the start region through its waypoints to the goal -- keeps ``clearance +
teacher.waypoint_tolerance`` (the teacher turns that early).  Every problem raises
:class:`ConfigError` naming the file and the key.  The metric queries of :class:`Scenario` take
and return metres, points of the scenario's :attr:`Scenario.dims` coordinates ((x, y) or
(x, y, z)).
"""

import itertools
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import yaml

from umanip_ros.core import paths
from umanip_ros.core.errors import ConfigError


# --------------------------------------------------------------------------- geometry

def _with_top(footprint, points, height):
    # The clearance of a solid with this footprint, standing up to ``height``, from 3-D points:
    # the larger of the distance beside the footprint and the height above the top.
    if height is None or points.shape[-1] < 3:
        return footprint
    return np.maximum(footprint, points[..., 2] - height)


@dataclass(frozen=True, eq=False)
class Box:
    """An axis-aligned box obstacle, in normalised plane units.

    ``center`` and ``half_extent`` are its footprint (u, v); ``height`` is its top above the
    plane (None: a wall through every height).
    """

    center: np.ndarray
    half_extent: np.ndarray
    height: float = None
    type = 'box'

    def signed_distance(self, points):
        """Clearance of each point (N, 2) or (N, 3) from the box; negative inside.

        For (u, v) points, and for walls, it is the distance to the footprint's rim.  For
        (u, v, w) points below a top it is the larger of that and the height above the top: the
        inflation of footprint and top at which the point would touch (the Euclidean distance
        except beside the top's edges, where it is less).
        """
        p = np.asarray(points, dtype=np.float64)
        q = np.abs(p[..., :2] - self.center) - self.half_extent
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        inside = np.minimum(q.max(axis=-1), 0.0)
        return _with_top(outside + inside, p, self.height)

    def contains(self, points, margin=0.0):
        """Whether each point lies inside the box grown by ``margin``."""
        return self.signed_distance(points) <= margin

    def to_dict(self):
        return {'type': self.type, 'center': self.center.tolist(),
                'half_extent': self.half_extent.tolist(), **_height_dict(self.height)}


@dataclass(frozen=True, eq=False)
class Circle:
    """A disc obstacle (an upright cylinder up to ``height``), in normalised plane units."""

    center: np.ndarray
    radius: float
    height: float = None
    type = 'circle'

    def signed_distance(self, points):
        """Clearance of each point (N, 2) or (N, 3) from the disc; negative inside (as
        :meth:`Box.signed_distance`)."""
        p = np.asarray(points, dtype=np.float64)
        d = p[..., :2] - self.center
        return _with_top(np.linalg.norm(d, axis=-1) - self.radius, p, self.height)

    def contains(self, points, margin=0.0):
        return self.signed_distance(points) <= margin

    def to_dict(self):
        return {'type': self.type, 'center': self.center.tolist(), 'radius': self.radius,
                **_height_dict(self.height)}


def _height_dict(height):
    return {} if height is None else {'height': height}


OBSTACLE_TYPES = {'box': Box, 'circle': Circle}


@dataclass(frozen=True, eq=False)
class Plane:
    """Where normalised points lie in ``lbr_link_0``: ``xy = origin[:2] + scale * uv``, and
    ``z = origin[2] + scale * w`` for a height w above the plane."""

    origin: np.ndarray
    scale: float


@dataclass(frozen=True, eq=False)
class StartRegion:
    center: np.ndarray
    half_extent: np.ndarray


@dataclass(frozen=True, eq=False)
class GoalRegion:
    center: np.ndarray
    radius: float


@dataclass(frozen=True, eq=False)
class Route:
    """One of the teacher's equally valid action choices: waypoints before the goal."""

    name: str
    weight: float
    waypoints: np.ndarray


@dataclass(frozen=True)
class TeacherConfig:
    """How the scripted teacher demonstrates (SI units)."""

    speed: float = 0.05
    noise: float = 0.15
    noise_correlation_s: float = 0.5
    rate_hz: float = 100.0
    waypoint_tolerance: float = 0.01
    route_choice: str = 'quota'
    seed: int = 0


@dataclass(frozen=True)
class EvaluationConfig:
    """How learned policies are evaluated (SI units)."""

    trials: int = 20
    timeout_s: float = 40.0
    max_speed: float = 0.1
    clearance: float = 0.015
    stall_window_s: float = 5.0
    seed: int = 1


DEFAULT_DEMONSTRATIONS = 10


# --------------------------------------------------------------------------- the scenario

#: The coordinates of a normalised point and of a point in metres, by the scenario's dims.
NORMALISED_AXES = {2: '[u, v]', 3: '[u, v, w]'}
METRIC_AXES = {2: '(x, y)', 3: '(x, y, z)'}


@dataclass(eq=False)
class Scenario:
    """A loaded, validated scenario.  Geometry attributes are normalised; queries use metres.

    The queries take and return points of :attr:`dims` coordinates, (x, y) or (x, y, z);
    :meth:`to_plane` and :meth:`from_plane` map points of either length.
    """

    name: str
    plane: Plane
    start: StartRegion
    goal: GoalRegion
    routes: list
    obstacles: list = field(default_factory=list)
    teacher: TeacherConfig = field(default_factory=TeacherConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    demonstrations: int = DEFAULT_DEMONSTRATIONS
    description: str = ''
    source: str = '<dict>'

    @property
    def dims(self):
        """2 for a planar scenario ((u, v) points), 3 for one with heights ((u, v, w))."""
        return len(self.start.center)

    def require_planar(self, user):
        """Raise :class:`ConfigError` unless the scenario is planar: ``user`` (e.g. 'the
        simulator') handles only planar scenarios."""
        if self.dims != 2:
            raise ConfigError(f'{self.source}: scenario {self.name!r} is 3-D (its points are '
                              f'[u, v, w]); {user} supports planar scenarios only ([u, v] '
                              'points)')

    # -- conversions ---------------------------------------------------------------------------
    def to_plane(self, points):
        """Normalised (..., 2) (u, v) or (..., 3) (u, v, w) -> metres (x, y) or (x, y, z) in
        ``lbr_link_0``."""
        p = _points(points)
        return self.plane.origin[:p.shape[-1]] + self.plane.scale * p

    def from_plane(self, points):
        """Metres (..., 2) or (..., 3) in ``lbr_link_0`` -> normalised, the same length."""
        p = _points(points)
        return (p - self.plane.origin[:p.shape[-1]]) / self.plane.scale

    def to_plane3(self, points):
        """Normalised (..., 2) or (..., 3) -> (..., 3) metres; (u, v) at the plane's height."""
        p = _points(points)
        if p.shape[-1] == 3:
            return self.to_plane(p)
        xy = self.to_plane(p)
        z = np.full(xy.shape[:-1] + (1,), self.plane.origin[2])
        return np.concatenate([xy, z], axis=-1)

    @property
    def height(self):
        """z of the plane in ``lbr_link_0`` (metres)."""
        return float(self.plane.origin[2])

    @property
    def goal_center_m(self):
        return self.to_plane(self.goal.center)

    @property
    def goal_radius_m(self):
        return float(self.goal.radius * self.plane.scale)

    @property
    def start_center_m(self):
        return self.to_plane(self.start.center)

    @property
    def route_names(self):
        return [r.name for r in self.routes]

    def route(self, name):
        """The route called ``name``."""
        for r in self.routes:
            if r.name == name:
                return r
        raise ConfigError(f'{self.source}: scenario {self.name!r} has no route {name!r}; '
                          f'expected one of {self.route_names}')

    def route_m(self, name):
        """The route's waypoints followed by the goal centre, (K + 1, dims) metres."""
        r = self.route(name)
        return self.to_plane(np.vstack([r.waypoints.reshape(-1, self.dims), self.goal.center]))

    # -- metric queries, vectorised over (..., dims) metres -----------------------------------
    def _normalised(self, points, what):
        p = np.asarray(points, dtype=np.float64)
        if p.ndim == 0 or p.shape[-1] != self.dims:
            raise ConfigError(f'{what}: expected points of shape (..., {self.dims}) in metres, '
                              f'{METRIC_AXES[self.dims]} in the {self.dims}-D scenario '
                              f'{self.name!r}, got shape {p.shape}')
        return self.from_plane(p)

    def signed_distance(self, points):
        """Clearance in metres from the nearest obstacle (negative inside; inf if none).

        The distance to the nearest obstacle surface; in 3-D, beside the top edge of an
        obstacle with a height, the clearance of the collision rule (see :meth:`Box.
        signed_distance`), so that ``collides`` is ``signed_distance <= clearance``.
        """
        uv = self._normalised(points, 'signed_distance')
        d = np.full(uv.shape[:-1], np.inf)
        for ob in self.obstacles:
            d = np.minimum(d, ob.signed_distance(uv))
        return d * self.plane.scale

    def collides(self, points, clearance=None):
        """Whether each point touches an obstacle inflated by ``clearance`` metres.

        ``clearance`` defaults to ``evaluation.clearance``; pass 0 for the bare obstacles.  In
        3-D an obstacle with a height is inflated sideways and upwards alike.
        """
        if clearance is None:
            clearance = self.evaluation.clearance
        return self.signed_distance(points) <= clearance

    def in_goal(self, points):
        """Whether each point lies in the goal region (a disc, in 3-D a ball)."""
        d = np.linalg.norm(self._normalised(points, 'in_goal') - self.goal.center, axis=-1)
        return d <= self.goal.radius

    def in_start(self, points):
        """Whether each point lies in the start region."""
        q = np.abs(self._normalised(points, 'in_start') - self.start.center)
        return np.all(q <= self.start.half_extent + 1e-12, axis=-1)

    def start_point(self, xy=None, rng=None):
        """Where to start, (dims,) metres: drawn from the start region with ``rng`` if one is
        given, else ``xy`` if given (dims finite numbers), else the start region's centre."""
        if rng is not None:
            return self.sample_starts(1, rng)[0]
        if xy is None:
            return self.start_center_m
        point = np.asarray(xy, dtype=np.float64)
        if point.shape != (self.dims,) or not np.all(np.isfinite(point)):
            names = {2: 'two', 3: 'three'}[self.dims]
            raise ConfigError(f'start point: expected {names} finite numbers (m), got {xy!r}')
        return point

    def sample_starts(self, n, rng=None):
        """``n`` points drawn uniformly from the start region, (n, dims) metres.

        ``rng`` is a ``numpy.random.Generator`` or anything ``default_rng`` accepts.
        """
        rng = np.random.default_rng(rng)
        uv = self.start.center + self.start.half_extent * rng.uniform(
            -1.0, 1.0, (int(n), self.dims))
        return self.to_plane(uv)

    def bounds_m(self, margin=0.1, axes='xy'):
        """``(min, max, min, max)`` in metres of two ``axes`` around all geometry (for plots).

        ``axes`` is ``'xy'`` (the top view) or, for a side view, ``'xz'`` or ``'yz'``; a planar
        scenario's geometry lies at the plane's height, obstacles with a height reach up to
        their top.  ``margin`` is added on every side, in normalised units.
        """
        if axes not in ('xy', 'xz', 'yz'):
            raise ConfigError(f"bounds_m: axes: expected 'xy', 'xz' or 'yz', got {axes!r}")
        pts = [self.start.center - self.start.half_extent,
               self.start.center + self.start.half_extent,
               self.goal.center - self.goal.radius, self.goal.center + self.goal.radius]
        for r in self.routes:
            pts += list(r.waypoints.reshape(-1, self.dims))
        pts = [self._lift(q) for q in pts]
        for ob in self.obstacles:
            ext = ob.half_extent if isinstance(ob, Box) else np.full(2, ob.radius)
            top = 0.0 if ob.height is None else ob.height
            pts += [np.append(ob.center - ext, 0.0), np.append(ob.center + ext, top)]
        pts = np.asarray(pts)
        lo = self.to_plane(pts.min(axis=0) - margin)
        hi = self.to_plane(pts.max(axis=0) + margin)
        i, j = ('xyz'.index(a) for a in axes)
        return float(lo[i]), float(hi[i]), float(lo[j]), float(hi[j])

    def _lift(self, point):
        # A normalised point with its height: a planar scenario's lie on the plane.
        return point if len(point) == 3 else np.append(point, 0.0)

    # -- (de)serialisation ---------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data, source='<dict>', default_name='scenario'):
        """Build and validate a scenario from the parsed YAML mapping."""
        return _parse(data, str(source), default_name)

    def to_dict(self):
        """The YAML mapping this scenario would be written as."""
        return {
            'name': self.name,
            'description': self.description,
            'plane': {'origin': self.plane.origin.tolist(), 'scale': self.plane.scale},
            'start': {'center': self.start.center.tolist(),
                      'half_extent': self.start.half_extent.tolist()},
            'goal': {'center': self.goal.center.tolist(), 'radius': self.goal.radius},
            'obstacles': [ob.to_dict() for ob in self.obstacles],
            'routes': [{'name': r.name, 'weight': r.weight,
                        'waypoints': r.waypoints.reshape(-1, self.dims).tolist()}
                       for r in self.routes],
            'teacher': {f.name: getattr(self.teacher, f.name) for f in fields(TeacherConfig)},
            'demonstrations': self.demonstrations,
            'evaluation': {f.name: getattr(self.evaluation, f.name)
                           for f in fields(EvaluationConfig)},
        }


def _points(a):
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] not in (2, 3):
        raise ConfigError(f'points must have shape (..., 2 or 3), got {a.shape}')
    return a


# --------------------------------------------------------------------------- loading

def list_scenarios():
    """Names of the scenarios shipped in ``paths.scenario_dir()``, sorted."""
    folder = paths.scenario_dir()
    return sorted(p.stem for p in folder.glob('*.yaml')) if folder.is_dir() else []


def scenario_path(name_or_path):
    """Resolve a bare name (``'one_obstacle'``) under the scenario folder, or take a path."""
    text = str(name_or_path)
    p = Path(text)
    if p.suffix in ('.yaml', '.yml') or p.parent != Path('.') or p.is_file():
        return p
    return paths.scenario_dir() / f'{text}.yaml'


def load_scenario(name_or_path):
    """Load and validate a scenario file, given by bare name or by path."""
    path = scenario_path(name_or_path)
    if not path.is_file():
        raise ConfigError(f'scenario file {path} does not exist; expected a path to a .yaml '
                          f'file or one of the shipped scenarios {list_scenarios()}')
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML: {exc}') from exc
    return _parse(data, str(path), path.stem)


class _Checker:
    """Reads values out of the parsed YAML, raising ConfigError that names the file and key."""

    def __init__(self, source):
        self.source = source

    def fail(self, key, expected, value):
        raise ConfigError(f'{self.source}: {key}: expected {expected}, got {value!r}')

    def mapping(self, data, key, allowed, required=()):
        if not isinstance(data, dict):
            self.fail(key or 'top level', 'a mapping', data)
        unknown = sorted(set(data) - set(allowed), key=str)
        if unknown:
            where = f'{key}.{unknown[0]}' if key else str(unknown[0])
            raise ConfigError(f'{self.source}: {where}: unknown key; expected one of '
                              f'{sorted(allowed)}')
        for name in required:
            if name not in data:
                where = f'{key}.{name}' if key else name
                raise ConfigError(f'{self.source}: {where}: missing required key')
        return data

    def number(self, value, key, low=None, strict=False):
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not np.isfinite(value):
            self.fail(key, 'a finite number', value)
        if low is not None and (value <= low if strict else value < low):
            self.fail(key, f'a number {">" if strict else ">="} {low}', value)
        return float(value)

    def integer(self, value, key, low):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            self.fail(key, f'an integer >= {low}', value)
        return int(value)

    def vector(self, value, key, n, low=None):
        if not isinstance(value, (list, tuple)) or len(value) != n:
            self.fail(key, f'a list of {n} numbers', value)
        return np.array([self.number(v, f'{key}[{i}]', low) for i, v in enumerate(value)])

    def dims(self, value, key):
        """How many coordinates the scenario's points have, from its first point ``value``."""
        if not isinstance(value, (list, tuple)) or len(value) not in NORMALISED_AXES:
            self.fail(key, 'a list of 2 numbers [u, v] (a planar scenario) or of 3 numbers '
                           '[u, v, w] (a 3-D one: w is the height above the plane)', value)
        return len(value)

    def point(self, value, key, dims, low=None):
        """A point of a scenario whose points have ``dims`` coordinates."""
        if not isinstance(value, (list, tuple)) or len(value) != dims:
            self.fail(key, f'a list of {dims} numbers {NORMALISED_AXES[dims]} like start.center '
                           f'(the scenario is {"3-D" if dims == 3 else "planar"})', value)
        return self.vector(value, key, dims, low)

    def string(self, value, key):
        if not isinstance(value, str) or not value.strip():
            self.fail(key, 'a non-empty string', value)
        return value


ROUTE_CHOICES = ('quota', 'random')


def _config(chk, data, key, cls, integers, choices=None):
    if data is None:
        return cls()
    names = [f.name for f in fields(cls)]
    chk.mapping(data, key, names)
    choices = choices or {}
    values = {}
    for name, value in data.items():
        if name in choices:
            if value not in choices[name]:
                chk.fail(f'{key}.{name}', f'one of {list(choices[name])}', value)
            values[name] = value
        elif name in integers:
            values[name] = chk.integer(value, f'{key}.{name}', integers[name])
        else:
            values[name] = chk.number(value, f'{key}.{name}', 0.0,
                                      strict=name not in ('noise', 'clearance'))
    return cls(**values)


def _parse(data, source, default_name):
    chk = _Checker(source)
    top = ('name', 'description', 'plane', 'start', 'goal', 'obstacles', 'routes', 'teacher',
           'demonstrations', 'evaluation')
    chk.mapping(data, '', top, required=('plane', 'start', 'goal', 'routes'))

    name = chk.string(data.get('name', default_name), 'name')
    description = data.get('description', '')
    if not isinstance(description, str):
        chk.fail('description', 'a string', description)

    pl = chk.mapping(data['plane'], 'plane', ('origin', 'scale'), ('origin', 'scale'))
    plane = Plane(chk.vector(pl['origin'], 'plane.origin', 3),
                  chk.number(pl['scale'], 'plane.scale', 0.0, strict=True))

    st = chk.mapping(data['start'], 'start', ('center', 'half_extent'), ('center', 'half_extent'))
    dims = chk.dims(st['center'], 'start.center')
    start = StartRegion(chk.point(st['center'], 'start.center', dims),
                        chk.point(st['half_extent'], 'start.half_extent', dims, low=0.0))

    go = chk.mapping(data['goal'], 'goal', ('center', 'radius'), ('center', 'radius'))
    goal = GoalRegion(chk.point(go['center'], 'goal.center', dims),
                      chk.number(go['radius'], 'goal.radius', 0.0, strict=True))

    obstacles = []
    raw_obstacles = data.get('obstacles') or []
    if not isinstance(raw_obstacles, list):
        chk.fail('obstacles', 'a list of obstacles', raw_obstacles)
    for i, ob in enumerate(raw_obstacles):
        key = f'obstacles[{i}]'
        if not isinstance(ob, dict):
            chk.fail(key, 'a mapping', ob)
        kind = ob.get('type')
        if kind not in OBSTACLE_TYPES:
            chk.fail(f'{key}.type', f'one of {sorted(OBSTACLE_TYPES)}', kind)
        size = 'half_extent' if kind == 'box' else 'radius'
        chk.mapping(ob, key, ('type', 'center', size, 'height'), ('center', size))
        center = chk.vector(ob['center'], f'{key}.center', 2)
        if kind == 'box':
            size = chk.vector(ob['half_extent'], f'{key}.half_extent', 2, low=0.0)
        else:
            size = chk.number(ob['radius'], f'{key}.radius', 0.0, strict=True)
        height = None
        if 'height' in ob:
            if dims != 3:
                raise ConfigError(f'{source}: {key}.height: a planar scenario has no heights '
                                  '(its obstacles are walls); with [u, v, w] points it is 3-D')
            height = chk.number(ob['height'], f'{key}.height', 0.0, strict=True)
        obstacles.append(OBSTACLE_TYPES[kind](center, size, height))

    raw_routes = data['routes']
    if not isinstance(raw_routes, list) or not raw_routes:
        chk.fail('routes', 'a non-empty list of routes', raw_routes)
    routes = []
    for i, r in enumerate(raw_routes):
        key = f'routes[{i}]'
        chk.mapping(r, key, ('name', 'weight', 'waypoints'), ('name',))
        rname = chk.string(r['name'], f'{key}.name')
        if rname in [q.name for q in routes]:
            chk.fail(f'{key}.name', 'a name no other route has', rname)
        weight = chk.number(r.get('weight', 1.0), f'{key}.weight', 0.0, strict=True)
        wps = r.get('waypoints') or []
        if not isinstance(wps, list):
            chk.fail(f'{key}.waypoints', f'a list of {NORMALISED_AXES[dims]} points', wps)
        wps = np.array([chk.point(w, f'{key}.waypoints[{j}]', dims) for j, w in enumerate(wps)])
        routes.append(Route(rname, weight, wps.reshape(-1, dims)))

    teacher = _config(chk, data.get('teacher'), 'teacher', TeacherConfig, {'seed': 0},
                      {'route_choice': ROUTE_CHOICES})
    evaluation = _config(chk, data.get('evaluation'), 'evaluation', EvaluationConfig,
                         {'seed': 0, 'trials': 1})
    demonstrations = chk.integer(data.get('demonstrations', DEFAULT_DEMONSTRATIONS),
                                 'demonstrations', 1)
    if teacher.speed > evaluation.max_speed:
        raise ConfigError(f'{source}: teacher.speed: expected at most evaluation.max_speed '
                          f'({evaluation.max_speed} m/s), got {teacher.speed}')

    scenario = Scenario(name=name, plane=plane, start=start, goal=goal, routes=routes,
                        obstacles=obstacles, teacher=teacher, evaluation=evaluation,
                        demonstrations=demonstrations, description=description, source=source)
    _check_solvable(scenario)
    return scenario


def _check_solvable(sc):
    """Raise ConfigError unless the goal, the start region and every route keep clearance."""
    if not sc.obstacles:
        return
    clearance = sc.evaluation.clearance
    label = f'obstacles inflated by evaluation.clearance = {clearance} m'

    def nearest(uv):
        d = [ob.signed_distance(uv) * sc.plane.scale for ob in sc.obstacles]
        return int(np.argmin(d)), float(np.min(d))

    i, d = nearest(sc.goal.center)
    if d - sc.goal_radius_m <= clearance:
        raise ConfigError(f'{sc.source}: goal: the goal region overlaps obstacles[{i}] ({label})')

    region = Box(sc.start.center[:2], sc.start.half_extent[:2])
    for i, ob in enumerate(sc.obstacles):
        # Exact: the gap between two boxes is the distance from one centre to the box of
        # summed half extents; a disc's is its centre's distance to the box less its radius.
        if isinstance(ob, Box):
            gap = Box(ob.center, ob.half_extent + region.half_extent).signed_distance(
                region.center)
        else:
            gap = region.signed_distance(ob.center) - ob.radius
        if sc.dims == 3 and ob.height is not None:
            # The clearance is the larger of the gap beside and the gap above, which depend on
            # (u, v) and on w alone: its least over the region is the larger of their least.
            gap = max(gap, sc.start.center[2] - sc.start.half_extent[2] - ob.height)
        if gap * sc.plane.scale <= clearance:
            raise ConfigError(f'{sc.source}: start: the start region overlaps obstacles[{i}] '
                              f'({label})')

    # The teacher turns for the next waypoint within waypoint_tolerance of this one, so its path
    # can stray that much from the route's polyline.
    room = clearance + sc.teacher.waypoint_tolerance
    label = (f'obstacles inflated by evaluation.clearance + teacher.waypoint_tolerance = '
             f'{room:g} m')
    corners = sc.start.center + sc.start.half_extent * np.array(
        [(0,) * sc.dims, *itertools.product((1, -1), repeat=sc.dims)])
    for k, route in enumerate(sc.routes):
        key = f'routes[{k}] ({route.name!r})'
        for j, w in enumerate(route.waypoints):
            i, d = nearest(w)
            if d <= room:
                raise ConfigError(f'{sc.source}: {key}.waypoints[{j}]: {w.tolist()} lies inside '
                                  f'obstacles[{i}] ({label})')
        for c in corners:
            poly = np.vstack([c, route.waypoints, sc.goal.center])
            for j in range(len(poly) - 1):
                n = max(int(np.ceil(np.linalg.norm(poly[j + 1] - poly[j]) / 0.005)), 1)
                seg = poly[j] + np.linspace(0.0, 1.0, n + 1)[:, None] * (poly[j + 1] - poly[j])
                worst = seg[np.argmin(sc.signed_distance(sc.to_plane(seg)))]
                i, d = nearest(worst)
                if d <= room:
                    leg = 'from the start region' if j == 0 else f'from waypoint {j - 1}'
                    raise ConfigError(f'{sc.source}: {key}.waypoints: the leg {leg} to '
                                      f'{poly[j + 1].tolist()} passes within {d:.3f} m of '
                                      f'obstacles[{i}] ({label})')
