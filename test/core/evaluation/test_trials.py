"""Tests of the trial bookkeeping (umanip_ros.core.evaluation.trials), on known answers."""

import numpy as np
import pytest

from umanip_ros.core.errors import DataError
from umanip_ros.core.evaluation.trials import Trial, summarize
from umanip_ros.core.task.scenario import load_scenario


@pytest.fixture(scope='module')
def scenario():
    return load_scenario('one_obstacle')


def test_success_at_the_goal(scenario):
    start, goal = scenario.start_center_m, scenario.goal_center_m
    trial = Trial(scenario, start, start_s=10.0)
    assert trial.pose(9.0, goal) is None  # before the start: ignored
    assert trial.pose(12.0, start) is None
    assert trial.pose(15.5, goal) == 'success'
    assert trial.duration_s == pytest.approx(5.5)
    # Later contacts do not change a finished trial.
    assert trial.touch(16.0, 'tool_stylus touches obstacle_0') == 'success'
    assert len(trial.path) == 3


def test_contact_is_a_collision(scenario):
    trial = Trial(scenario, scenario.start_center_m, start_s=0.0)
    assert trial.touch(-0.5, 'old report') is None
    assert trial.touch(2.0, 'tool_stylus touches obstacle_0') == 'collision'
    assert trial.contact == 'tool_stylus touches obstacle_0'
    assert trial.pose(3.0, scenario.goal_center_m) == 'collision'


def test_timeout_and_stall(scenario):
    ev = scenario.evaluation
    start = scenario.start_center_m
    still = Trial(scenario, start, start_s=1.0)
    moving = Trial(scenario, start, start_s=1.0)
    for t in np.arange(1.0, 1.0 + ev.timeout_s + 0.5, 0.5):
        still.pose(t, start + [0.0, 1e-4 * np.sin(t)])
        # Half the max speed back and forth over the y range: moves, but never arrives.
        moving.pose(t, start + [0.0, 0.1 * np.sin(t / 2)])
    assert still.outcome == moving.outcome == 'timeout'
    assert still.duration_s == pytest.approx(ev.timeout_s)
    assert still.stalled() and not moving.stalled()
    result = summarize(scenario, [still, moving])
    assert (result.trials, result.timeouts, result.stalls, result.successes) == (2, 2, 1, 0)
    assert result.stalled.tolist() == [True, False]


def test_summarize(scenario):
    a = Trial(scenario, scenario.start_center_m, 0.0)
    a.pose(5.0, scenario.goal_center_m)
    b = Trial(scenario, scenario.start_center_m, 0.0)
    b.touch(1.0, 'x')
    r = summarize(scenario, [a, b])
    assert (r.successes, r.collisions, r.timeouts) == (1, 1, 0)
    assert r.durations_s.tolist() == [5.0, 1.0]
    assert r.starts.shape == (2, 2) and len(r.paths) == 2
    with pytest.raises(DataError, match=r'trials \[0\]'):
        summarize(scenario, [Trial(scenario, scenario.start_center_m, 0.0)])
