"""Obstacle-avoidance scenarios: the plane, the start and goal regions, the obstacles, the routes.

A scenario is one YAML file under ``config/scenarios/``; anyone can add one without code.  The
geometry is written in normalised plane coordinates (u, v), about [-1, 1] as in the paper's plots,
and the file says how they map onto the robot's plane in metres in ``lbr_link_0``::

    x = origin[0] + scale * u,   y = origin[1] + scale * v,   z = origin[2]  (tool pointing down)

Units: every length in the geometry sections (``start``, ``goal``, ``obstacles``, ``routes``) is
normalised; the ``teacher`` and ``evaluation`` sections describe behaviour on the robot and are in
SI units (metres, m/s, s, Hz).  Schema (keys marked * are required, the others default to the
values shown)::

    name: one_obstacle                   # defaults to the file name
    description: free text
    plane*: {origin: [0.48, 0.0, 0.55], scale: 0.2}     # metres, metres per normalised unit
    start*: {center: [0.9, 0.0], half_extent: [0.04, 0.12]}   # start region, a box
    goal*: {center: [-0.8, 0.0], radius: 0.08}              # goal region, a disc
    obstacles:                           # default: none
      - {type: box, center: [0.1, 0.0], half_extent: [0.2, 0.25]}
      - {type: circle, center: [0.0, 0.5], radius: 0.1}
    routes*:                             # the teacher's equally valid action choices
      - {name: left, weight: 0.5, waypoints: [[0.5, 0.5], [-0.3, 0.55]]}
      - {name: right, weight: 0.5, waypoints: [[0.5, -0.5], [-0.3, -0.55]]}
    teacher:
      speed: 0.05                # m/s, the teacher's cruising speed
      noise: 0.15                # std of the heading (rad) and relative speed wobble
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
and return metres.
"""

from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import yaml

from umanip_ros.core import paths
from umanip_ros.core.errors import ConfigError


# --------------------------------------------------------------------------- geometry

@dataclass(frozen=True, eq=False)
class Box:
    """An axis-aligned box obstacle, in normalised plane units."""

    center: np.ndarray
    half_extent: np.ndarray
    type = 'box'

    def signed_distance(self, uv):
        """Distance from each point of ``uv`` (N, 2) to the surface; negative inside."""
        q = np.abs(np.asarray(uv, dtype=np.float64) - self.center) - self.half_extent
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        inside = np.minimum(q.max(axis=-1), 0.0)
        return outside + inside

    def contains(self, uv, margin=0.0):
        """Whether each point lies inside the box grown by ``margin``."""
        return self.signed_distance(uv) <= margin

    def to_dict(self):
        return {'type': self.type, 'center': self.center.tolist(),
                'half_extent': self.half_extent.tolist()}


@dataclass(frozen=True, eq=False)
class Circle:
    """A disc obstacle, in normalised plane units."""

    center: np.ndarray
    radius: float
    type = 'circle'

    def signed_distance(self, uv):
        """Distance from each point of ``uv`` (N, 2) to the rim; negative inside."""
        d = np.asarray(uv, dtype=np.float64) - self.center
        return np.linalg.norm(d, axis=-1) - self.radius

    def contains(self, uv, margin=0.0):
        return self.signed_distance(uv) <= margin

    def to_dict(self):
        return {'type': self.type, 'center': self.center.tolist(), 'radius': self.radius}


OBSTACLE_TYPES = {'box': Box, 'circle': Circle}


@dataclass(frozen=True, eq=False)
class Plane:
    """Where normalised (u, v) lies in ``lbr_link_0``: ``xy = origin[:2] + scale * uv``."""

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

@dataclass(eq=False)
class Scenario:
    """A loaded, validated scenario.  Geometry attributes are normalised; queries use metres."""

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

    # -- conversions ---------------------------------------------------------------------------
    def to_plane(self, uv):
        """Normalised (..., 2) -> metres (..., 2) in ``lbr_link_0``."""
        return self.plane.origin[:2] + self.plane.scale * _points(uv, 'uv')

    def from_plane(self, xy):
        """Metres (..., 2) in ``lbr_link_0`` -> normalised (..., 2)."""
        return (_points(xy, 'xy') - self.plane.origin[:2]) / self.plane.scale

    def to_plane3(self, uv):
        """Normalised (..., 2) -> (..., 3) metres, at the plane's height."""
        xy = self.to_plane(uv)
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
        """The route's waypoints followed by the goal centre, (K + 1, 2) metres."""
        r = self.route(name)
        return self.to_plane(np.vstack([r.waypoints.reshape(-1, 2), self.goal.center]))

    # -- metric queries, vectorised over (..., 2) metres -------------------------------------
    def signed_distance(self, xy):
        """Distance in metres to the nearest obstacle surface (negative inside; inf if none)."""
        uv = self.from_plane(xy)
        d = np.full(uv.shape[:-1], np.inf)
        for ob in self.obstacles:
            d = np.minimum(d, ob.signed_distance(uv))
        return d * self.plane.scale

    def collides(self, xy, clearance=None):
        """Whether each point touches an obstacle inflated by ``clearance`` metres.

        ``clearance`` defaults to ``evaluation.clearance``; pass 0 for the bare obstacles.
        """
        if clearance is None:
            clearance = self.evaluation.clearance
        return self.signed_distance(xy) <= clearance

    def in_goal(self, xy):
        """Whether each point lies in the goal region."""
        d = np.linalg.norm(self.from_plane(xy) - self.goal.center, axis=-1)
        return d <= self.goal.radius

    def in_start(self, xy):
        """Whether each point lies in the start region."""
        q = np.abs(self.from_plane(xy) - self.start.center)
        return np.all(q <= self.start.half_extent + 1e-12, axis=-1)

    def start_point(self, xy=None, rng=None):
        """Where to start, (2,) metres: drawn from the start region with ``rng`` if one is given,
        else ``xy`` if given (two finite numbers), else the start region's centre."""
        if rng is not None:
            return self.sample_starts(1, rng)[0]
        if xy is None:
            return self.start_center_m
        point = np.asarray(xy, dtype=np.float64)
        if point.shape != (2,) or not np.all(np.isfinite(point)):
            raise ConfigError(f'start point: expected two finite numbers (m), got {xy!r}')
        return point

    def sample_starts(self, n, rng=None):
        """``n`` points drawn uniformly from the start region, (n, 2) metres.

        ``rng`` is a ``numpy.random.Generator`` or anything ``default_rng`` accepts.
        """
        rng = np.random.default_rng(rng)
        uv = self.start.center + self.start.half_extent * rng.uniform(-1.0, 1.0, (int(n), 2))
        return self.to_plane(uv)

    def bounds_m(self, margin=0.1):
        """``(xmin, xmax, ymin, ymax)`` in metres around all geometry (for plots).

        ``margin`` is added on every side, in normalised units.
        """
        pts = [self.start.center - self.start.half_extent,
               self.start.center + self.start.half_extent,
               self.goal.center - self.goal.radius, self.goal.center + self.goal.radius]
        for ob in self.obstacles:
            ext = ob.half_extent if isinstance(ob, Box) else np.full(2, ob.radius)
            pts += [ob.center - ext, ob.center + ext]
        for r in self.routes:
            pts += list(r.waypoints.reshape(-1, 2))
        pts = np.asarray(pts)
        lo = self.to_plane(pts.min(axis=0) - margin)
        hi = self.to_plane(pts.max(axis=0) + margin)
        return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])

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
                        'waypoints': r.waypoints.reshape(-1, 2).tolist()} for r in self.routes],
            'teacher': {f.name: getattr(self.teacher, f.name) for f in fields(TeacherConfig)},
            'demonstrations': self.demonstrations,
            'evaluation': {f.name: getattr(self.evaluation, f.name)
                           for f in fields(EvaluationConfig)},
        }


def _points(a, what):
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != 2:
        raise ConfigError(f'{what} must have shape (..., 2), got {a.shape}')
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
    start = StartRegion(chk.vector(st['center'], 'start.center', 2),
                        chk.vector(st['half_extent'], 'start.half_extent', 2, low=0.0))

    go = chk.mapping(data['goal'], 'goal', ('center', 'radius'), ('center', 'radius'))
    goal = GoalRegion(chk.vector(go['center'], 'goal.center', 2),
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
        if kind == 'box':
            chk.mapping(ob, key, ('type', 'center', 'half_extent'), ('center', 'half_extent'))
            obstacles.append(Box(chk.vector(ob['center'], f'{key}.center', 2),
                                 chk.vector(ob['half_extent'], f'{key}.half_extent', 2,
                                            low=0.0)))
        else:
            chk.mapping(ob, key, ('type', 'center', 'radius'), ('center', 'radius'))
            obstacles.append(Circle(chk.vector(ob['center'], f'{key}.center', 2),
                                    chk.number(ob['radius'], f'{key}.radius', 0.0,
                                               strict=True)))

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
            chk.fail(f'{key}.waypoints', 'a list of [u, v] points', wps)
        wps = np.array([chk.vector(w, f'{key}.waypoints[{j}]', 2) for j, w in enumerate(wps)])
        routes.append(Route(rname, weight, wps.reshape(-1, 2)))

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

    region = Box(sc.start.center, sc.start.half_extent)
    for i, ob in enumerate(sc.obstacles):
        # Exact: the gap between two boxes is the distance from one centre to the box of
        # summed half extents; a disc's is its centre's distance to the box less its radius.
        if isinstance(ob, Box):
            gap = Box(ob.center, ob.half_extent + region.half_extent).signed_distance(
                region.center)
        else:
            gap = region.signed_distance(ob.center) - ob.radius
        if gap * sc.plane.scale <= clearance:
            raise ConfigError(f'{sc.source}: start: the start region overlaps obstacles[{i}] '
                              f'({label})')

    # The teacher turns for the next waypoint within waypoint_tolerance of this one, so its path
    # can stray that much from the route's polyline.
    room = clearance + sc.teacher.waypoint_tolerance
    label = (f'obstacles inflated by evaluation.clearance + teacher.waypoint_tolerance = '
             f'{room:g} m')
    corners = sc.start.center + sc.start.half_extent * np.array(
        [[0, 0], [1, 1], [1, -1], [-1, 1], [-1, -1]])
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
