"""Shared factories for the core tests."""

import numpy as np
import pytest


def fork_demos(n_demos=8, seed=0, dt=0.02, speed=0.6, noise=0.03, sides=None, spread=0.08):
    """Toy 'one obstacle' demonstrations: from x=0.9 around an obstacle at the origin to x=-0.8.

    Odd demonstrations pass above (+y), even ones below; ``sides`` overrides the choice.  Returns
    states, actions, episodes, and the side of each demonstration.
    """
    rng = np.random.default_rng(seed)
    states, actions, episodes, chosen = [], [], [], []
    for e in range(n_demos):
        side = (1 if e % 2 else -1) if sides is None else sides[e]
        chosen.append(side)
        p = np.array([0.9, rng.uniform(-spread, spread)])
        waypoints = [np.array([0.4, 0.5 * side]), np.array([-0.3, 0.5 * side]),
                     np.array([-0.8, 0.0])]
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
    return np.array(states), np.array(actions), np.array(episodes), np.array(chosen)


@pytest.fixture
def make_fork_demos():
    return fork_demos
