"""Scenario files: every shipped one loads, bad ones name the key, the metric queries are right."""

import copy
import math
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
import yaml

from umanip_ros.core.errors import ConfigError
from umanip_ros.core.task.scenario import (Box, Circle, EvaluationConfig, Scenario, TeacherConfig,
                                           list_scenarios, load_scenario)

REPO = Path(__file__).resolve().parents[3]
SHIPPED = sorted(p.stem for p in (REPO / 'config' / 'scenarios').glob('*.yaml'))


@pytest.fixture(autouse=True)
def share_dir(monkeypatch):
    # Resolve bare scenario names in this checkout whether or not the package is installed.
    monkeypatch.setenv('UMANIP_SHARE_DIR', str(REPO))


def test_the_paper_scenarios_and_our_own_are_shipped():
    assert {'one_obstacle', 'two_obstacles'} <= set(SHIPPED)
    assert len(SHIPPED) >= 4
    assert list_scenarios() == SHIPPED


@pytest.mark.parametrize('name', SHIPPED)
def test_every_shipped_scenario_loads(name):
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.source.endswith(f'{name}.yaml')
    assert sc.routes and sc.demonstrations >= 1
    # The same file loads by path too.
    assert load_scenario(REPO / 'config' / 'scenarios' / f'{name}.yaml').name == name


def test_scenario_1_matches_the_paper():
    sc = load_scenario('one_obstacle')
    np.testing.assert_allclose(sc.start.center, [0.9, 0.0])
    np.testing.assert_allclose(sc.goal.center, [-0.8, 0.0])
    assert len(sc.obstacles) == 1 and sc.demonstrations == 10
    assert sorted(sc.route_names) == ['left', 'right']
    # The first leg of each route runs at 45 degrees toward -x, to opposite sides in y.
    for r, sign in ((sc.route('left'), 1), (sc.route('right'), -1)):
        leg = r.waypoints[0] - sc.start.center
        assert leg[0] < 0 and np.sign(leg[1]) == sign
        assert math.degrees(math.atan2(abs(leg[1]), -leg[0])) == pytest.approx(45.0, abs=1.0)
    # The straight line from start to goal runs through the box.
    line = np.linspace(sc.start.center, sc.goal.center, 50)
    assert sc.collides(sc.to_plane(line), clearance=0.0).any()


def test_scenario_2_matches_the_paper():
    sc = load_scenario('two_obstacles')
    np.testing.assert_allclose(sc.start.center, [0.0, -0.9])
    np.testing.assert_allclose(sc.goal.center, [0.0, 0.9])
    assert len(sc.obstacles) == 2 and sc.demonstrations == 8 and len(sc.routes) == 4
    for r in sc.routes:
        # Every route meets the others between the obstacles, at (0, 0).
        assert np.min(np.linalg.norm(r.waypoints, axis=1)) < 1e-9
    firsts = {np.sign(r.waypoints[0][0]) for r in sc.routes}
    assert firsts == {-1.0, 1.0}


@pytest.mark.parametrize('name', ['one_obstacle', 'two_obstacles'])
def test_paper_scenarios_spell_out_the_defaults(name):
    # One home for defaults: the dataclass and the paper's files agree.
    sc = load_scenario(name)
    assert sc.teacher == TeacherConfig()
    assert sc.evaluation == EvaluationConfig()
    raw = yaml.safe_load((REPO / 'config' / 'scenarios' / f'{name}.yaml').read_text())
    assert set(raw['teacher']) == {f.name for f in fields(TeacherConfig)}
    assert set(raw['evaluation']) == {f.name for f in fields(EvaluationConfig)}
    assert sc.plane.scale == 0.2
    np.testing.assert_allclose(sc.plane.origin, [0.48, 0.0, 0.55])


def test_round_trip_through_dict():
    sc = load_scenario('two_obstacles')
    again = Scenario.from_dict(sc.to_dict(), source='copy')
    assert again.to_dict() == sc.to_dict()


# --------------------------------------------------------------------------- bad files

def _valid(name='one_obstacle'):
    return yaml.safe_load((REPO / 'config' / 'scenarios' / f'{name}.yaml').read_text())


def drop(key):
    def f(d):
        del d[key]
    return f


def put(path, value):
    def f(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return f


def _mutations():
    return [
        ('missing goal', drop('goal'), 'goal: missing required key'),
        ('start centre of 4', put(['start', 'center'], [0.9, 0.0, 0.0, 0.0]),
         'start.center: expected a list of 2 numbers [u, v] (a planar scenario) or of 3'),
        ('start centre of 3, the rest of 2', put(['start', 'center'], [0.9, 0.0, 0.0]),
         'start.half_extent: expected a list of 3 numbers [u, v, w] like start.center (the '
         'scenario is 3-D)'),
        ('height in a planar scenario', put(['obstacles', 0, 'height'], 0.2),
         'obstacles[0].height: a planar scenario has no heights'),
        ('negative radius', put(['goal', 'radius'], -0.1), 'goal.radius: expected a number > 0'),
        ('string scale', put(['plane', 'scale'], 'big'), 'plane.scale: expected a finite number'),
        ('unknown obstacle', put(['obstacles', 0, 'type'], 'triangle'),
         "obstacles[0].type: expected one of ['box', 'circle']"),
        ('negative half extent', put(['obstacles', 0, 'half_extent'], [0.1, -0.2]),
         'obstacles[0].half_extent[1]: expected a number >= 0'),
        ('waypoint in obstacle', put(['routes', 0, 'waypoints'], [[0.28, 0.0]]),
         "routes[0] ('left').waypoints[0]: [0.28, 0.0] lies inside obstacles[0]"),
        ('leg through obstacle', put(['routes', 1, 'waypoints'], [[0.5, -0.5], [0.0, -0.05]]),
         "routes[1] ('right').waypoints: the leg from waypoint 0"),
        ('typo in teacher', put(['teacher', 'speeed'], 0.05), 'teacher.speeed: unknown key'),
        ('typo at top', put(['demonstration'], 3), 'demonstration: unknown key'),
        ('duplicate route', put(['routes', 1, 'name'], 'left'),
         'routes[1].name: expected a name no other route has'),
        ('no routes', put(['routes'], []), 'routes: expected a non-empty list'),
        ('float demos', put(['demonstrations'], 2.5), 'demonstrations: expected an integer >= 1'),
        ('teacher too fast', put(['teacher', 'speed'], 0.5),
         'teacher.speed: expected at most evaluation.max_speed'),
        ('bad route choice', put(['teacher', 'route_choice'], 'alternate'),
         "teacher.route_choice: expected one of ['quota', 'random']"),
        ('goal in obstacle', put(['goal', 'center'], [0.1, 0.0]),
         'goal: the goal region overlaps obstacles[0]'),
        ('start on obstacle', put(['start', 'half_extent'], [0.7, 0.1]),
         'start: the start region overlaps obstacles[0]'),
        ('bool seed', put(['evaluation', 'seed'], True), 'evaluation.seed: expected an integer'),
    ]


def _mutations_3d():
    # over_or_around: the box's footprint is (0.1, 0) +- (0.2, 0.3), its top at w = 0.2; with
    # clearance and waypoint tolerance a route keeps 0.125 units.
    over = ['routes', 0, 'waypoints']
    return [
        ('waypoint of 2 in 3-D', put(over, [[0.45, 0.0, 0.4], [-0.35, 0.0]]),
         'routes[0].waypoints[1]: expected a list of 3 numbers [u, v, w] like start.center '
         '(the scenario is 3-D), got [-0.35, 0.0]'),
        ('goal centre of 2 in 3-D', put(['goal', 'center'], [-0.8, 0.0]),
         'goal.center: expected a list of 3 numbers [u, v, w]'),
        ('zero height', put(['obstacles', 0, 'height'], 0.0),
         'obstacles[0].height: expected a number > 0'),
        ('string height', put(['obstacles', 0, 'height'], 'low'),
         'obstacles[0].height: expected a finite number'),
        ('obstacle centre of 3', put(['obstacles', 0, 'center'], [0.1, 0.0, 0.0]),
         'obstacles[0].center: expected a list of 2 numbers'),
        ('waypoint just above the top', put(over, [[0.1, 0.0, 0.3]]),
         "routes[0] ('over').waypoints[0]: [0.1, 0.0, 0.3] lies inside obstacles[0]"),
        ('flying too low over the box', put(over, [[0.45, 0.0, 0.3], [-0.35, 0.0, 0.3]]),
         "routes[0] ('over').waypoints: the leg from waypoint 0 to [-0.35, 0.0, 0.3]"),
        ('box too tall to go over', put(['obstacles', 0, 'height'], 0.4),
         "routes[0] ('over').waypoints: the leg from waypoint 0"),
        ('goal on the box', put(['goal', 'center'], [0.1, 0.0, 0.35]),
         'goal: the goal region overlaps obstacles[0]'),
        ('start on the box', put(['start', 'center'], [0.1, 0.0, 0.25]),
         'start: the start region overlaps obstacles[0]'),
    ]


BAD = [('one_obstacle', *m) for m in _mutations()] + \
    [('over_or_around', *m) for m in _mutations_3d()]


@pytest.mark.parametrize('base,label,mutate,message', BAD, ids=[m[1] for m in BAD])
def test_bad_files_name_the_file_and_key(tmp_path, base, label, mutate, message):
    data = copy.deepcopy(_valid(base))
    mutate(data)
    path = tmp_path / 'broken.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert str(path) in str(err.value)
    assert message in str(err.value)


def test_unreadable_files(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('plane: {origin: [0.5\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_scenario(bad)
    listy = tmp_path / 'list.yaml'
    listy.write_text('- 1\n- 2\n')
    with pytest.raises(ConfigError, match='top level: expected a mapping'):
        load_scenario(listy)
    with pytest.raises(ConfigError, match='one_obstacle'):
        load_scenario('no_such_scenario')


# --------------------------------------------------------------------------- geometry

def test_plane_mapping_and_round_trip():
    sc = load_scenario('one_obstacle')
    np.testing.assert_allclose(sc.to_plane([0.0, 0.0]), [0.48, 0.0])
    np.testing.assert_allclose(sc.to_plane([[1.0, -1.0], [-0.5, 0.25]]),
                               [[0.68, -0.2], [0.38, 0.05]])
    np.testing.assert_allclose(sc.to_plane3([1.0, 1.0]), [0.68, 0.2, 0.55])
    uv = np.random.default_rng(0).uniform(-1, 1, (100, 2))
    np.testing.assert_allclose(sc.from_plane(sc.to_plane(uv)), uv, atol=1e-12)
    np.testing.assert_allclose(sc.goal_center_m, [0.48 - 0.16, 0.0])
    assert sc.goal_radius_m == pytest.approx(0.02)


def test_box_and_circle_signed_distance():
    box = Box(np.array([0.0, 0.0]), np.array([0.2, 0.1]))
    d = box.signed_distance(np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.5], [0.1, 0.05]]))
    np.testing.assert_allclose(d, [-0.1, 0.3, math.hypot(0.3, 0.4), -0.05])
    circle = Circle(np.array([1.0, 0.0]), 0.5)
    np.testing.assert_allclose(circle.signed_distance(np.array([[1.0, 0.0], [2.0, 0.0]])),
                               [-0.5, 0.5])
    assert circle.contains(np.array([1.59, 0.0]), margin=0.1)
    assert not circle.contains(np.array([1.61, 0.0]), margin=0.1)


def test_collides_on_known_points():
    sc = load_scenario('one_obstacle')   # box centre (0.28, 0), half extent (0.12, 0.25) units
    centre = sc.to_plane([0.28, 0.0])
    right_edge = sc.to_plane([0.4, 0.0])
    gap = np.array([0.01, 0.0])
    pts = np.stack([centre, right_edge + gap, right_edge + 2 * gap, sc.start_center_m])
    assert sc.collides(pts).tolist() == [True, True, False, False]      # clearance 0.015 m
    assert sc.collides(pts, clearance=0.0).tolist() == [True, False, False, False]
    np.testing.assert_allclose(sc.signed_distance(pts[1:3]), [0.01, 0.02], atol=1e-12)
    assert sc.collides(centre) and sc.collides(centre).shape == ()


def test_in_goal_in_start_and_start_sampling():
    sc = load_scenario('one_obstacle')
    g, r = sc.goal_center_m, sc.goal_radius_m
    pts = np.stack([g, g + [0.9 * r, 0.0], g + [0.0, 1.1 * r], sc.start_center_m])
    assert sc.in_goal(pts).tolist() == [True, True, False, False]
    starts = sc.sample_starts(200, 3)
    assert starts.shape == (200, 2) and sc.in_start(starts).all()
    np.testing.assert_array_equal(starts, sc.sample_starts(200, 3))
    assert not np.allclose(starts, sc.sample_starts(200, 4))
    # The region is a box of +-0.04 x +-0.15 units: samples fill it.
    span = (starts.max(axis=0) - starts.min(axis=0)) / sc.plane.scale
    assert span[0] > 0.07 and span[1] > 0.2


@pytest.mark.parametrize('name', SHIPPED)
def test_bounds_hold_all_geometry(name):
    sc = load_scenario(name)
    xmin, xmax, ymin, ymax = sc.bounds_m()
    pts = [sc.goal_center_m, sc.start_center_m] + [sc.route_m(r) for r in sc.route_names]
    pts = np.vstack(pts)
    assert (pts[:, 0] > xmin).all() and (pts[:, 0] < xmax).all()
    assert (pts[:, 1] > ymin).all() and (pts[:, 1] < ymax).all()


def test_dict_scenario_with_a_circle_and_defaults():
    sc = Scenario.from_dict({
        'plane': {'origin': [0.5, 0.1, 0.3], 'scale': 0.2},
        'start': {'center': [-1.0, 0.0], 'half_extent': [0.0, 0.0]},
        'goal': {'center': [1.0, 0.0], 'radius': 0.1},
        'obstacles': [{'type': 'circle', 'center': [0.0, 0.0], 'radius': 0.2}],
        'routes': [{'name': 'up', 'waypoints': [[0.0, 0.8]]}],
    }, default_name='tiny')
    assert sc.name == 'tiny' and sc.teacher == TeacherConfig() and sc.demonstrations == 10
    assert sc.route('up').weight == 1.0
    # Radius 0.2 units + clearance 0.015 m (0.075 units).
    assert sc.collides(sc.to_plane([0.0, 0.27])) and not sc.collides(sc.to_plane([0.0, 0.28]))
    with pytest.raises(ConfigError, match="no route 'down'"):
        sc.route('down')


# --------------------------------------------------------------------------- 3-D

def test_over_or_around_is_3d_with_a_low_box():
    sc = load_scenario('over_or_around')
    assert sc.dims == 3 and load_scenario('one_obstacle').dims == 2
    box = sc.obstacles[0]
    assert box.type == 'box' and box.height * sc.plane.scale == pytest.approx(0.04)
    # Start and goal at the plane's height; the routes: one lifts over the box, one goes round.
    assert sc.start_center_m[2] == sc.goal_center_m[2] == sc.height
    over, around = sc.route_m('over'), sc.route_m('around')
    assert over.shape == around.shape == (3, 3)
    assert over[:2, 2].min() > sc.height + box.height * sc.plane.scale
    np.testing.assert_allclose(around[:, 2], sc.height)
    assert (np.abs(around[:2, 1]) > 0.06).all() and np.allclose(over[:, 1], 0.0)
    # Straight from the start to the goal at the plane's height runs into the box.
    line = np.linspace(sc.start.center, sc.goal.center, 50)
    assert sc.collides(sc.to_plane(line), clearance=0.0).any()
    assert [r.weight for r in sc.routes] == [0.5, 0.5] and sc.demonstrations == 10


def test_3d_plane_mapping():
    sc = load_scenario('over_or_around')
    np.testing.assert_allclose(sc.to_plane([1.0, 1.0, 1.0]), [0.68, 0.2, 0.75])
    np.testing.assert_allclose(sc.to_plane([1.0, 1.0]), [0.68, 0.2])   # a footprint point
    np.testing.assert_allclose(sc.to_plane3([1.0, 1.0, 0.5]), [0.68, 0.2, 0.65])
    np.testing.assert_allclose(sc.to_plane3([1.0, 1.0]), [0.68, 0.2, 0.55])
    uvw = np.random.default_rng(0).uniform(-1, 1, (100, 3))
    np.testing.assert_allclose(sc.from_plane(sc.to_plane(uvw)), uvw, atol=1e-12)
    with pytest.raises(ConfigError, match=r'shape \(\.\.\., 2 or 3\)'):
        sc.to_plane([1.0, 1.0, 1.0, 1.0])


def test_3d_collision_below_and_above_the_box_top():
    sc = load_scenario('over_or_around')   # box (0.5, 0) +- (0.04, 0.06) m, top z = 0.59 m
    assert sc.evaluation.clearance == 0.015
    above = np.array([[0.5, 0.0, z] for z in (0.55, 0.589, 0.591, 0.604, 0.606, 0.7)])
    assert sc.collides(above).tolist() == [True, True, True, True, False, False]
    bare = sc.collides(above, clearance=0.0)
    assert bare.tolist() == [True, True, False, False, False, False]
    beside = np.array([[0.54 + dx, 0.0, 0.55] for dx in (0.014, 0.016)])
    assert sc.collides(beside).tolist() == [True, False]
    # Beside and above the top edge at once: the footprint grown by c and the top raised by c
    # make a square edge, not a rounded one (0.014 m both ways is 0.0198 m away).
    assert sc.collides([0.554, 0.0, 0.604])
    assert not sc.collides([0.554, 0.0, 0.606]) and not sc.collides([0.556, 0.0, 0.604])
    np.testing.assert_allclose(
        sc.signed_distance([[0.5, 0.0, 0.62], [0.56, 0.0, 0.55], [0.5, 0.0, 0.57],
                            [0.5, 0.0, 0.55]]), [0.03, 0.02, -0.02, -0.04], atol=1e-12)
    assert sc.collides(above[0]).shape == ()


def test_3d_walls_block_every_height():
    data = {
        'plane': {'origin': [0.5, 0.0, 0.55], 'scale': 0.2},
        'start': {'center': [-1.0, 0.0, 0.0], 'half_extent': [0.0, 0.0, 0.0]},
        'goal': {'center': [1.0, 0.0, 0.0], 'radius': 0.1},
        'obstacles': [{'type': 'circle', 'center': [0.0, 0.0], 'radius': 0.2},
                      {'type': 'circle', 'center': [0.0, -0.6], 'radius': 0.2, 'height': 0.1}],
        'routes': [{'name': 'up', 'waypoints': [[0.0, 0.8, 0.0]]}],
    }
    sc = Scenario.from_dict(data, default_name='walls')
    assert sc.obstacles[0].height is None and sc.obstacles[1].height == 0.1
    high = sc.to_plane([[0.0, 0.0, 5.0], [0.0, -0.6, 5.0], [0.0, -0.6, 0.1]])
    assert sc.collides(high).tolist() == [True, False, True]
    again = Scenario.from_dict(sc.to_dict(), source='copy')
    assert again.to_dict() == sc.to_dict() and again.dims == 3
    assert 'height' not in sc.to_dict()['obstacles'][0]


def test_3d_goal_ball_start_box_and_sampling():
    sc = load_scenario('over_or_around')
    g, r = sc.goal_center_m, sc.goal_radius_m
    pts = np.stack([g, g + [0.0, 0.0, 0.9 * r], g + [0.0, 0.0, 1.1 * r],
                    g + [0.6 * r, 0.0, 0.6 * r], g + [0.0, 0.8 * r, -0.8 * r]])
    assert sc.in_goal(pts).tolist() == [True, True, False, True, False]
    starts = sc.sample_starts(200, 3)
    assert starts.shape == (200, 3) and sc.in_start(starts).all()
    np.testing.assert_allclose(starts[:, 2], sc.height)          # half extent 0 in w
    assert not sc.in_start(sc.start_center_m + [0.0, 0.0, 0.001])
    np.testing.assert_array_equal(sc.start_point(), sc.start_center_m)
    np.testing.assert_array_equal(sc.start_point([0.66, 0.0, 0.55]), [0.66, 0.0, 0.55])
    with pytest.raises(ConfigError, match='three finite numbers'):
        sc.start_point([0.66, 0.0])


def test_queries_want_points_of_the_scenarios_dims():
    flat, tall = load_scenario('one_obstacle'), load_scenario('over_or_around')
    with pytest.raises(ConfigError, match=r"in_goal: expected points of shape \(\.\.\., 3\) "
                                          r"in metres, \(x, y, z\)"):
        tall.in_goal(tall.goal_center_m[:2])
    with pytest.raises(ConfigError, match=r'signed_distance: expected points of shape '
                                          r'\(\.\.\., 2\)'):
        flat.collides([0.5, 0.0, 0.55])
    with pytest.raises(ConfigError, match='in_start'):
        tall.in_start(np.zeros((4, 2)))


def test_3d_bounds_and_side_view():
    sc = load_scenario('over_or_around')
    xmin, xmax, zmin, zmax = sc.bounds_m(axes='xz')
    top = sc.route_m('over')[:, 2].max()
    assert zmin < sc.height < top < zmax
    assert sc.bounds_m(axes='xz')[:2] == sc.bounds_m()[:2]
    # A planar scenario's side view: everything at the plane's height, walls included.
    flat = load_scenario('one_obstacle')
    _, _, zmin, zmax = flat.bounds_m(axes='xz')
    assert zmin == pytest.approx(flat.height - 0.1 * flat.plane.scale)
    assert zmax == pytest.approx(flat.height + 0.1 * flat.plane.scale)
    with pytest.raises(ConfigError, match="axes: expected 'xy', 'xz' or 'yz'"):
        sc.bounds_m(axes='zz')


def test_only_planar_users_refuse_3d_scenarios():
    load_scenario('one_obstacle').require_planar('the simulator')
    with pytest.raises(ConfigError, match=r"over_or_around.yaml: scenario 'over_or_around' is "
                                          r'3-D .*; the simulator supports planar scenarios'):
        load_scenario('over_or_around').require_planar('the simulator')
