"""The scripted teacher: seeded, inconsistent on purpose, and always safe and successful."""

import hashlib
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from umanip_ros.core.errors import ConfigError, DataError, UmanipError
from umanip_ros.core.task.scenario import Route, load_scenario
from umanip_ros.core.teleop.teacher import ScriptedTeacher, generate_demonstrations, to_dataset

REPO = Path(__file__).resolve().parents[3]
SHIPPED = sorted(p.stem for p in (REPO / 'config' / 'scenarios').glob('*.yaml'))


@pytest.fixture(autouse=True)
def share_dir(monkeypatch):
    monkeypatch.setenv('UMANIP_SHARE_DIR', str(REPO))


@pytest.fixture(scope='module')
def demos():
    # Every shipped scenario once, with its own number of demonstrations and seed.
    out = {}
    for name in SHIPPED:
        sc = load_scenario(REPO / 'config' / 'scenarios' / f'{name}.yaml')
        out[name] = (sc, generate_demonstrations(sc))
    return out


@pytest.mark.parametrize('name', SHIPPED)
def test_every_demonstration_reaches_the_goal_without_collision(demos, name):
    sc, ds = demos[name]
    assert len(ds) == sc.demonstrations
    for d in ds:
        assert not sc.collides(d.positions).any()       # inflated by evaluation.clearance
        assert sc.in_goal(d.positions[-1]) and not sc.in_goal(d.positions[:-1]).any()
        np.testing.assert_array_equal(d.velocities[-1], np.zeros(sc.dims))
        assert sc.in_start(d.start) and np.array_equal(d.positions[0], d.start)
        speed = np.linalg.norm(d.velocities, axis=1)
        assert speed.max() <= sc.evaluation.max_speed
        # The point mass integrates the commands exactly.
        dt = 1.0 / sc.teacher.rate_hz
        np.testing.assert_allclose(np.diff(d.positions, axis=0), d.velocities[:-1] * dt,
                                   atol=1e-12)
        np.testing.assert_allclose(d.times_s, np.arange(len(d)) * dt)


@pytest.mark.parametrize('name', SHIPPED)
def test_several_routes_appear_by_their_weights(demos, name):
    sc, ds = demos[name]
    counts = Counter(d.route for d in ds)
    assert len(counts) == min(len(sc.routes), sc.demonstrations)
    w = np.array([r.weight for r in sc.routes])
    expected = sc.demonstrations * w / w.sum()
    for r, e in zip(sc.routes, expected):
        assert abs(counts.get(r.name, 0) - e) < 1.0


def test_scenario_1_sizes_match_the_paper_setting(demos):
    sc, ds = demos['one_obstacle']
    lengths = [len(d) for d in ds]
    assert all(700 <= n <= 1000 for n in lengths)
    assert 8000 <= sum(lengths) <= 10000
    assert Counter(d.route for d in ds) == {'left': 5, 'right': 5}


def test_deterministic_per_seed():
    sc = load_scenario('one_obstacle')
    a = generate_demonstrations(sc, n=4, seed=3)
    b = generate_demonstrations(sc, n=4, seed=3)
    c = generate_demonstrations(sc, n=4, seed=4)
    for x, y in zip(a, b):
        assert x.route == y.route
        np.testing.assert_array_equal(x.positions, y.positions)
        np.testing.assert_array_equal(x.velocities, y.velocities)
    assert not np.array_equal(a[0].start, c[0].start)
    # begin(index) does not depend on which demonstrations came before it.
    t = ScriptedTeacher(sc, seed=3, n_demonstrations=4)
    start, route = t.begin(2)
    np.testing.assert_array_equal(start, a[2].start)
    assert route == a[2].route


def test_route_plans_are_mixed_but_not_trivial():
    sc = load_scenario('one_obstacle')
    plans = {tuple(ScriptedTeacher(sc, seed=s).route_plan()) for s in range(20)}
    assert len(plans) > 10        # the order really is random
    for plan in plans:
        assert Counter(plan) == {'left': 5, 'right': 5}
    # Every block of consecutive demonstrations is mixed, not only the first.
    t = ScriptedTeacher(sc, seed=0, n_demonstrations=3)
    for block in range(10):
        assert len(set(t.route_plan(block))) == 2


def test_random_route_choice_keeps_two_routes_even_with_extreme_weights():
    sc = load_scenario('one_obstacle')
    routes = [replace(sc.routes[0], weight=0.999), replace(sc.routes[1], weight=0.001)]
    sc = replace(sc, routes=routes, teacher=replace(sc.teacher, route_choice='random'))
    for seed in range(5):
        plan = ScriptedTeacher(sc, seed=seed, n_demonstrations=10).route_plan()
        assert set(plan) == {'left', 'right'}
    # With even weights the random draw is free: over many seeds the split varies.
    even = replace(sc, routes=[replace(r, weight=1.0) for r in sc.routes])
    splits = {Counter(ScriptedTeacher(even, seed=s).route_plan())['left'] for s in range(30)}
    assert len(splits) >= 3 and all(1 <= k <= 9 for k in splits)


def test_scenario_1_conflict_near_the_start(demos):
    # The paper's Figure 6: near the start the two action choices differ in the sign of vy and
    # agree in vx.
    sc, ds = demos['one_obstacle']
    first = {'left': [], 'right': []}
    for d in ds:
        first[d.route].append(d.velocities[:100].mean(axis=0))   # the first second
    left, right = np.mean(first['left'], axis=0), np.mean(first['right'], axis=0)
    assert left[1] > 0.02 and right[1] < -0.02
    assert left[0] < -0.02 and right[0] < -0.02
    assert abs(left[0] - right[0]) < 0.2 * abs(left[0])
    # At 45 degrees |vx| and |vy| are alike.
    assert abs(left[1]) == pytest.approx(abs(left[0]), rel=0.3)


def test_scenario_2_conflicts_at_the_start_and_between_the_obstacles(demos):
    sc, ds = demos['two_obstacles']
    middle = sc.to_plane([0.0, 0.0])
    for d in ds:
        assert np.min(np.linalg.norm(d.positions - middle, axis=1)) < 0.02
        vx0 = d.velocities[:100, 0].mean()
        assert np.sign(vx0) == (-1 if d.route.startswith('left') else 1)
        # Leaving the middle toward the second obstacle's side.
        near = np.argmin(np.linalg.norm(d.positions - middle, axis=1))
        vx1 = d.velocities[near + 50:near + 150, 0].mean()
        assert np.sign(vx1) == (-1 if d.route.endswith('left') else 1)


def test_command_is_closed_loop_and_stops_in_the_goal():
    sc = load_scenario('one_obstacle')
    t = ScriptedTeacher(sc, noise=0.0)
    with pytest.raises(UmanipError, match='begin'):
        t.command(sc.start_center_m)
    start, route = t.begin(0, route='left')
    assert route == 'left' and t.route == 'left'
    v = t.command(sc.start_center_m)
    assert np.linalg.norm(v) == pytest.approx(sc.teacher.speed)
    # Without noise it heads at the first waypoint (45 degrees up-left from the centre).
    assert v[0] < 0 and v[1] > 0 and v[0] == pytest.approx(-v[1], rel=0.05)
    # Close to the goal it slows down; in the goal it lets go and stays done.
    direct = replace(sc, routes=[Route('direct', 1.0, np.zeros((0, 2)))])
    t = ScriptedTeacher(direct, noise=0.0)
    t.begin(0)
    near = sc.goal_center_m + [1.5 * sc.goal_radius_m, 0.0]
    v = t.command(near)
    assert v[0] < 0 and abs(v[1]) < 1e-12
    assert np.linalg.norm(v) < 0.9 * sc.teacher.speed
    assert not t.done
    np.testing.assert_array_equal(t.command(sc.goal_center_m), [0.0, 0.0])
    assert t.done
    np.testing.assert_array_equal(t.command(near), [0.0, 0.0])
    with pytest.raises(ConfigError, match="no route 'middle'"):
        ScriptedTeacher(sc).begin(1, route='middle')


def test_noise_free_teacher_follows_its_route():
    sc = load_scenario('one_obstacle')
    d = generate_demonstrations(sc, n=2, noise=0.0)[0]
    # Every waypoint is passed within the waypoint tolerance.
    for w in sc.route_m(d.route)[:-1]:
        assert np.min(np.linalg.norm(d.positions - w, axis=1)) <= sc.teacher.waypoint_tolerance
    speed = np.linalg.norm(d.velocities[:200], axis=1)
    np.testing.assert_allclose(speed, sc.teacher.speed)


def test_a_scenario_with_no_room_is_reported():
    sc = load_scenario('one_obstacle')
    tight = replace(sc, evaluation=replace(sc.evaluation, clearance=0.07))
    with pytest.raises(ConfigError, match='give the route more room'):
        generate_demonstrations(tight, n=2)
    slow = replace(sc, evaluation=replace(sc.evaluation, timeout_s=2.0))
    with pytest.raises(ConfigError, match='did not reach the goal'):
        generate_demonstrations(slow, n=1)


def test_to_dataset_stacks_demonstrations(demos):
    sc, ds = demos['two_obstacles']
    data = to_dataset(ds)
    assert len(data) == sum(len(d) for d in ds) and data.n_episodes == len(ds)
    np.testing.assert_array_equal(data.states[:len(ds[0])], ds[0].positions)
    np.testing.assert_array_equal(data.actions[-len(ds[-1]):], ds[-1].velocities)
    assert np.all(np.diff(data.stamps_ns) > 0)
    assert np.all(np.diff(data.episodes) >= 0)


def test_teacher_policy_keeps_one_teacher_per_row(teacher_policy):
    sc = load_scenario('one_obstacle')
    policy = teacher_policy(sc, 2, route='right')
    xy = np.stack([sc.start_center_m, sc.start_center_m + [0.0, 0.01]])
    v = policy(xy)
    assert v.shape == (2, 2) and (v[:, 1] < 0).all()


def test_planar_demonstrations_are_pinned():
    # The data sets of the planar scenarios, bit for bit as they were before scenarios could be
    # 3-D: the benchmarks' numbers over teacher seeds stay comparable across that change.
    sc = load_scenario('one_obstacle')
    demos = generate_demonstrations(sc, seed=0)
    data = to_dataset(demos)
    digest = hashlib.sha256()
    for a in (data.states, data.actions, data.episodes, data.stamps_ns):
        digest.update(np.ascontiguousarray(a).tobytes())
    assert [len(d) for d in demos] == [763, 875, 810, 842, 809, 860, 770, 880, 844, 799]
    assert [d.route for d in demos] == ['left', 'right', 'left', 'left', 'left', 'right',
                                        'right', 'right', 'left', 'right']
    # A few values first, so that a failure on another platform's libm shows how far off it is.
    np.testing.assert_allclose(demos[0].start, [0.6582128212105824, 0.0042161529805826775],
                               rtol=1e-12)
    np.testing.assert_allclose(demos[3].positions[-1], [0.33528630001475207,
                                                        0.012688103796892803], rtol=1e-12)
    np.testing.assert_allclose(demos[7].velocities[100], [-0.041162193771428594,
                                                          -0.01828776181469062], rtol=1e-12)
    assert digest.hexdigest() == \
        'e676fd3e5d00c06cdd16bbf8ab0d5b05e44b7451c8014f99ea6be98bd044864a'


# --------------------------------------------------------------------------- 3-D

@pytest.mark.parametrize('seed', [1, 2, 3, 4, 5])
def test_3d_teacher_lifts_over_or_goes_around_safely(seed):
    sc = load_scenario('over_or_around')
    box = sc.obstacles[0]
    top = sc.height + box.height * sc.plane.scale
    demos = generate_demonstrations(sc, n=4, seed=seed)
    assert {d.route for d in demos} == {'over', 'around'}
    for d in demos:
        assert d.positions.shape == d.velocities.shape == (len(d), 3)
        assert not sc.collides(d.positions).any() and sc.in_goal(d.positions[-1])
        assert np.linalg.norm(d.velocities, axis=1).max() <= sc.evaluation.max_speed
        over_box = box.contains(sc.from_plane(d.positions[:, :2]))
        if d.route == 'over':
            # Up, above the box's top (with its clearance) while over it, then down again.
            assert over_box.any()
            assert d.positions[over_box, 2].min() > top + sc.evaluation.clearance
            assert d.positions[-1, 2] - sc.height <= sc.goal_radius_m < top - sc.height
        else:
            # Around it at the plane's height: the wobble moves it up and down by mm only.
            assert not over_box.any()
            assert np.abs(d.positions[:, 2] - sc.height).max() < 0.02


def test_3d_conflict_near_the_start_is_vz_against_vy():
    sc = load_scenario('over_or_around')
    first = {'over': [], 'around': []}
    for d in generate_demonstrations(sc):
        first[d.route].append(d.velocities[:100].mean(axis=0))   # the first second
    over, around = np.mean(first['over'], axis=0), np.mean(first['around'], axis=0)
    assert over[2] > 0.02 and abs(over[1]) < 0.005
    assert around[1] < -0.02 and abs(around[2]) < 0.005
    assert over[0] < -0.02 and around[0] < -0.02
    assert abs(over[0] - around[0]) < 0.25 * abs(over[0])


def test_noise_free_3d_teacher_follows_its_route():
    sc = load_scenario('over_or_around')
    for d in generate_demonstrations(sc, n=2, noise=0.0):
        for w in sc.route_m(d.route)[:-1]:
            assert np.min(np.linalg.norm(d.positions - w, axis=1)) <= \
                sc.teacher.waypoint_tolerance
        np.testing.assert_allclose(np.linalg.norm(d.velocities[:200], axis=1),
                                   sc.teacher.speed)


def test_3d_wobble_is_alike_sideways_and_up_and_down():
    # In the middle of the around route's straight leg along -x at the plane's height, the
    # direction wobbles as much in y as in z: the rotation has no preferred axis.
    sc = load_scenario('over_or_around')
    sideways, vertical = [], []
    for d in generate_demonstrations(sc, n=10, seed=7):
        if d.route != 'around':
            continue
        u = sc.from_plane(d.positions)[:, 0]
        v = d.velocities[(u < 0.3) & (u > -0.2)]
        sideways.append(np.arcsin(v[:, 1] / np.linalg.norm(v, axis=1)))
        vertical.append(np.arcsin(v[:, 2] / np.linalg.norm(v, axis=1)))
    sideways, vertical = np.concatenate(sideways), np.concatenate(vertical)
    assert len(sideways) > 1000
    assert 0.05 < vertical.std() < sc.teacher.noise
    assert 0.7 < sideways.std() / vertical.std() < 1.4
    # The speed wobble stays the planar teacher's: within SPEED_FACTOR_RANGE of the speed.
    speed = np.linalg.norm(v, axis=1) / sc.teacher.speed
    assert speed.min() >= 0.5 - 1e-12 and speed.max() <= 1.5 + 1e-12


def test_3d_commands_want_3d_positions():
    sc = load_scenario('over_or_around')
    t = ScriptedTeacher(sc)
    start, _ = t.begin(0)
    assert start.shape == (3,) and t.command(start).shape == (3,)
    with pytest.raises(DataError, match=r"expected a position of 3 numbers \(m\) for scenario "
                                        r"'over_or_around', got shape \(2,\)"):
        t.command(start[:2])


def test_to_dataset_names_the_third_axis():
    sc = load_scenario('over_or_around')
    demos = generate_demonstrations(sc, n=2, seed=1)
    data = to_dataset(demos)
    assert data.state_names == ('x', 'y', 'z') and data.action_names == ('vx', 'vy', 'vz')
    assert data.states.shape == data.actions.shape == (sum(len(d) for d in demos), 3)
    flat = to_dataset(generate_demonstrations(load_scenario('one_obstacle'), n=2))
    assert flat.state_names == ('x', 'y') and flat.action_names == ('vx', 'vy')
    with pytest.raises(DataError, match='mixed'):
        to_dataset([demos[0], generate_demonstrations(load_scenario('one_obstacle'), n=2)[0]])
