"""Shared factories for the core tests: toy fork demonstrations, batched scripted teachers."""

import numpy as np
import pytest

from umanip_ros.core.teleop.teacher import ScriptedTeacher


def waypoint_demos(routes, seed=0, dt=0.02, speed=0.6, noise=0.03, start=(0.9, 0.0),
                   spread=0.08):
    """Toy demonstrations, one per list of waypoints in ``routes``, from a start near ``start``.

    Each steers straight at its next waypoint with a little action noise.  Returns states,
    actions and episodes.
    """
    rng = np.random.default_rng(seed)
    states, actions, episodes = [], [], []
    for e, waypoints in enumerate(routes):
        p = np.array([start[0], start[1] + rng.uniform(-spread, spread)])
        waypoints = [np.asarray(w, dtype=np.float64) for w in waypoints]
        w = 0
        while w < len(waypoints):
            d = waypoints[w] - p
            if np.linalg.norm(d) < 0.05:
                w += 1
                continue
            v = speed * d / np.linalg.norm(d) + rng.normal(0.0, noise, 2)
            states.append(p.copy())
            actions.append(v)
            episodes.append(e)
            p = p + v * dt
    return np.array(states), np.array(actions), np.array(episodes)


def around(side, height=0.5):
    """The waypoints past an obstacle at the origin, above (side 1) or below (-1)."""
    return [(0.4, height * side), (-0.3, height * side), (-0.8, 0.0)]


def fork_demos(n_demos=8, seed=0, dt=0.02, speed=0.6, noise=0.03, sides=None, spread=0.08):
    """Toy 'one obstacle' demonstrations: from x=0.9 around an obstacle at the origin to x=-0.8.

    Odd demonstrations pass above (+y), even ones below; ``sides`` overrides the choice.  Returns
    states, actions, episodes, and the side of each demonstration.
    """
    sides = [1 if e % 2 else -1 for e in range(n_demos)] if sides is None else list(sides)
    states, actions, episodes = waypoint_demos([around(k) for k in sides], seed, dt, speed,
                                               noise, spread=spread)
    return states, actions, episodes, np.array(sides)


@pytest.fixture
def make_fork_demos():
    return fork_demos


@pytest.fixture
def make_waypoint_demos():
    return waypoint_demos


@pytest.fixture(name='around')
def around_fixture():
    return around


def _teacher_policy(scenario, n, route=None, noise=0.0, seed=None, dt=None):
    """A batched closed-loop policy of ``n`` teachers, one per row, for ``pointmass.evaluate``.

    Row ``i`` is always driven by teacher ``i`` (the evaluator keeps rows fixed), each on
    ``route`` (default: its planned route) with ``noise`` (default 0: the oracle).  ``dt``
    should match the evaluator's step (default: one period at ``teacher.rate_hz``).
    """
    teachers = []
    for i in range(int(n)):
        t = ScriptedTeacher(scenario, seed=seed, noise=noise)
        t.begin(i, route=route)
        teachers.append(t)
    dt = 1.0 / scenario.teacher.rate_hz if dt is None else float(dt)

    def policy(xy):
        return np.stack([t.command(p, dt) for t, p in zip(teachers, np.asarray(xy))])
    return policy


@pytest.fixture
def teacher_policy():
    """``teacher_policy(scenario, n, route=None, noise=0.0, seed=None, dt=None)``."""
    return _teacher_policy
