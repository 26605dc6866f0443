"""The point-mass evaluator: collisions, timeouts, stalls and successes on known policies."""

import hashlib
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from umanip_ros.core.errors import DataError
from umanip_ros.core.evaluation.pointmass import evaluate, evaluation_starts
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.teleop.teacher import ScriptedTeacher

REPO = Path(__file__).resolve().parents[3]


def scenario(name, **evaluation):
    sc = load_scenario(REPO / 'config' / 'scenarios' / f'{name}.yaml')
    return replace(sc, evaluation=replace(sc.evaluation, **evaluation)) if evaluation else sc


def straight_at_goal(sc, speed=0.05):
    def policy(xy):
        d = sc.goal_center_m - xy
        return speed * d / np.linalg.norm(d, axis=1, keepdims=True)
    return policy


def check_counts(res):
    assert res.successes + res.collisions + res.timeouts == res.trials == len(res.outcomes)
    for kind in ('success', 'collision', 'timeout'):
        assert res.outcomes.count(kind) == getattr(res, kind + 'es' if kind == 'success'
                                                   else kind + 's')
    assert 0 <= res.stalls <= res.timeouts


@pytest.mark.parametrize('name', ['one_obstacle', 'two_obstacles'])
def test_straight_at_the_goal_collides(name):
    sc = scenario(name)
    res = evaluate(straight_at_goal(sc), sc)
    check_counts(res)
    assert res.trials == sc.evaluation.trials == 20
    assert res.collisions == 20 and res.successes == 0
    # Each path ends where it first touched the inflated obstacle, and not before.
    for p in res.paths:
        hit = sc.collides(p)
        assert hit[-1] and not hit[:-1].any()


def test_zero_policy_times_out_and_stalls():
    sc = scenario('one_obstacle', timeout_s=6.0)
    res = evaluate(lambda xy: np.zeros_like(xy), sc, n_trials=5)
    check_counts(res)
    assert res.timeouts == 5 and res.stalls == 5 and res.stalled.all()
    np.testing.assert_allclose(res.durations_s, 6.0)
    assert all(len(p) == 601 for p in res.paths)


def test_dithering_on_the_spot_is_a_stall_but_slow_progress_is_not():
    sc = scenario('one_obstacle', timeout_s=6.0)
    step = [0]

    def dither(xy):
        step[0] += 1
        return np.tile([0.0, 0.05 if step[0] % 2 else -0.05], (len(xy), 1))
    res = evaluate(dither, sc, n_trials=3, record_paths=False)
    assert res.timeouts == 3 and res.stalls == 3 and res.paths is None

    def creep(xy):              # 10 % of max_speed away from everything, toward +x
        return np.tile([0.01, 0.0], (len(xy), 1))
    res = evaluate(creep, sc, n_trials=3)
    assert res.timeouts == 3 and res.stalls == 0


@pytest.mark.parametrize('name', ['one_obstacle', 'two_obstacles'])
def test_oracle_teacher_succeeds_in_every_trial_on_every_route(name, teacher_policy):
    sc = scenario(name)
    for route in sc.route_names:
        res = evaluate(teacher_policy(sc, sc.evaluation.trials, route=route), sc)
        check_counts(res)
        assert res.successes == res.trials == 20, route
        for p in res.paths:
            assert sc.in_goal(p[-1]) and not sc.collides(p).any()


def test_speed_is_clamped_to_max_speed(teacher_policy):
    sc = scenario('uneven_split')
    res = evaluate(teacher_policy(sc, 4, route='below'), sc, n_trials=4)
    fast = evaluate(lambda xy: 100.0 * teacher_policy(sc, 4, route='below')(xy), sc, n_trials=4)
    assert res.successes == 4
    dt = 1.0 / sc.teacher.rate_hz
    for p in fast.paths:
        steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
        assert steps.max() <= sc.evaluation.max_speed * dt + 1e-12
        assert steps.max() > 0.99 * sc.evaluation.max_speed * dt


def test_starts_are_deterministic_and_not_the_teachers():
    sc = scenario('one_obstacle')
    a, b = evaluation_starts(sc), evaluation_starts(sc)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (20, 2) and sc.in_start(a).all()
    assert not np.allclose(a, evaluation_starts(sc, seed=2))
    # Even with the teacher's seed the points differ from the demonstrations' starts.
    t = ScriptedTeacher(sc, seed=sc.evaluation.seed)
    teacher_starts = np.stack([t.begin(i)[0] for i in range(20)])
    assert np.min(np.linalg.norm(a[:, None] - teacher_starts[None], axis=2)) > 1e-6
    res = evaluate(lambda xy: np.zeros_like(xy), scenario('one_obstacle', timeout_s=0.5))
    np.testing.assert_array_equal(res.starts, a)


def test_given_starts_and_outcomes_per_trial(teacher_policy):
    sc = scenario('one_obstacle', timeout_s=20.0)
    inside = sc.to_plane(sc.obstacles[0].center)  # in the box: collides at once
    starts = np.stack([sc.start_center_m, inside, sc.goal_center_m])
    res = evaluate(teacher_policy(sc, 3, route='left'), sc, starts=starts)
    assert res.outcomes == ['success', 'collision', 'success']
    assert res.durations_s[1] == 0.0 and res.durations_s[2] == 0.0
    assert len(res.paths[1]) == 1
    d = res.to_dict()
    assert 'paths' not in d and d['successes'] == 2 and d['success_rate'] == pytest.approx(2 / 3)
    json.dumps(d)


def test_bad_policies_are_reported():
    sc = scenario('one_obstacle', timeout_s=1.0)
    with pytest.raises(DataError, match=r'expected \(4, 2\)'):
        evaluate(lambda xy: np.zeros(3), sc, n_trials=4)
    with pytest.raises(DataError, match='NaN'):
        evaluate(lambda xy: np.full_like(xy, np.nan), sc, n_trials=4)
    with pytest.raises(DataError, match='starts'):
        evaluate(lambda xy: xy, sc, starts=np.zeros((3, 3)))


def test_planar_rollouts_are_pinned(teacher_policy):
    # Noisy teachers as the policy: the planar evaluator's paths, bit for bit as they were
    # before scenarios could be 3-D.
    sc = scenario('one_obstacle')
    res = evaluate(teacher_policy(sc, 20, noise=0.15, seed=5), sc)
    assert res.successes == 20
    np.testing.assert_allclose(res.durations_s[:4], [8.97, 8.12, 7.99, 8.36], atol=1e-9)
    digest = hashlib.sha256()
    for p in res.paths:
        digest.update(p.tobytes())
    assert digest.hexdigest() == \
        '7e15516faf7d2a295d90cb26a83a77787de3a9b57631deffea6ec357acfeb568'


# --------------------------------------------------------------------------- 3-D

def fly_over(sc, speed=0.05, altitude=0.07):
    """Straight up to ``altitude`` (m) above the plane, across at that height until past the
    box, then straight at the goal."""
    box = sc.obstacles[0]
    past = sc.to_plane(box.center - box.half_extent)[0] - 2 * sc.evaluation.clearance
    cruise = sc.height + altitude

    def policy(p):
        v = np.zeros_like(p)
        climbing = (p[:, 0] > past) & (p[:, 2] < cruise - 1e-3)
        crossing = (p[:, 0] > past) & ~climbing
        v[climbing, 2] = speed
        v[crossing, 0] = -speed
        rest = ~(climbing | crossing)
        d = sc.goal_center_m - p[rest]
        v[rest] = speed * d / np.linalg.norm(d, axis=1, keepdims=True)
        return v
    return policy


def test_3d_flying_up_and_over_succeeds():
    sc = scenario('over_or_around')
    res = evaluate(fly_over(sc), sc)
    check_counts(res)
    assert res.successes == res.trials == 20
    assert res.starts.shape == (20, 3) and sc.in_start(res.starts).all()
    top = sc.height + sc.obstacles[0].height * sc.plane.scale
    for p in res.paths:
        assert p.shape[1] == 3 and sc.in_goal(p[-1]) and not sc.collides(p).any()
        assert p[:, 2].max() > top + sc.evaluation.clearance


def test_3d_straight_into_the_box_collides():
    sc = scenario('over_or_around')
    res = evaluate(straight_at_goal(sc), sc)      # at the plane's height, under the box's top
    check_counts(res)
    assert res.collisions == res.trials == 20
    for p in res.paths:
        hit = sc.collides(p)
        assert hit[-1] and not hit[:-1].any()
        np.testing.assert_allclose(p[:, 2], sc.height)
    # Flying too low (the top is 0.04 m up, the clearance 0.015 m) hits it too.
    low = evaluate(fly_over(sc, altitude=0.05), sc, n_trials=3)
    assert low.collisions == 3


@pytest.mark.parametrize('route', ['over', 'around'])
def test_3d_oracle_teacher_succeeds_on_each_route(route, teacher_policy):
    sc = scenario('over_or_around')
    res = evaluate(teacher_policy(sc, 5, route=route), sc, n_trials=5)
    assert res.successes == 5


def test_3d_wants_3d_starts_and_commands():
    sc = scenario('over_or_around', timeout_s=1.0)
    with pytest.raises(DataError, match=r"starts must be an \(N, 3\) array of metres for the "
                                        r"3-D scenario 'over_or_around', got \(2, 2\)"):
        evaluate(lambda p: p, sc, starts=np.zeros((2, 2)))
    with pytest.raises(DataError, match=r'expected \(4, 3\) velocities'):
        evaluate(lambda p: p[:, :2], sc, n_trials=4)
