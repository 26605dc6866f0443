"""Shared factories for the core tests: toy fork demonstrations, batched scripted teachers.

The toy waypoint demonstrations they build on are in ``test/conftest.py`` (the node tests write
them into bags too).
"""

import numpy as np
import pytest

from umanip_ros.core.teleop.teacher import ScriptedTeacher


@pytest.fixture
def make_fork_demos(make_waypoint_demos, around):
    """``fork_demos(n_demos=8, seed=0, dt=0.02, speed=0.6, noise=0.03, sides=None, spread=0.08)``.

    Toy 'one obstacle' demonstrations: from x=0.9 around an obstacle at the origin to x=-0.8.
    Odd demonstrations pass above (+y), even ones below; ``sides`` overrides the choice.  Returns
    states, actions, episodes, and the side of each demonstration.
    """
    def fork_demos(n_demos=8, seed=0, dt=0.02, speed=0.6, noise=0.03, sides=None, spread=0.08):
        sides = [1 if e % 2 else -1 for e in range(n_demos)] if sides is None else list(sides)
        states, actions, episodes = make_waypoint_demos([around(k) for k in sides], seed, dt,
                                                        speed, noise, spread=spread)
        return states, actions, episodes, np.array(sides)
    return fork_demos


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
