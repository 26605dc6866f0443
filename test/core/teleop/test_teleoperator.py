"""The scripted operator: buttons, steering through the space mouse, letting go, timeouts.

A point mass stands in for the robot, driven the way a relay drives the real one: the latest
``/spacenav/twist`` holds until 0.2 s without a new one, then zero.
"""

import numpy as np
import pytest

from umanip_ros.core.errors import ConfigError, UmanipError
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.teleop import teleoperator as op
from umanip_ros.core.teleop.spacenav import ButtonGestures, SpaceMouse
from umanip_ros.core.teleop.teacher import ScriptedTeacher

DT = 0.01
STALE_S = 0.2


def make_operator(**kwargs):
    scenario = load_scenario('one_obstacle')
    teacher = ScriptedTeacher(scenario, seed=0, n_demonstrations=2)
    return scenario, op.Operator(teacher, SpaceMouse(seed=0), **kwargs)


def demonstrate(operator, index, freeze=False, max_s=80.0):
    """Run one demonstration on a point mass; returns the outputs and the path."""
    start, _ = operator.begin(index)
    xy = start.copy()
    held, held_at = np.zeros(2), -np.inf
    outputs, path = [], []
    t = 0.0
    operator.go(t)
    while operator.state not in op.FINISHED and t < max_s:
        for out in operator.poll(t, xy):
            outputs.append(out)
            if out.twist is not None:
                held, held_at = out.twist[:2], t
        command = held if t - held_at <= STALE_S else np.zeros(2)
        if not freeze:
            xy = xy + command * DT
        path.append(xy.copy())
        t += DT
    return outputs, np.array(path)


def test_a_demonstration_presses_start_moves_lets_go_and_presses_stop():
    scenario, operator = make_operator()
    outputs, path = demonstrate(operator, 0)
    assert operator.state == op.STATE_DONE
    assert operator.teacher.done and scenario.in_goal(path[-1])
    assert not scenario.collides(path, clearance=0.0).any()

    presses = [o for o in outputs if o.twist is None]
    assert [o.buttons for o in presses] == [[1, 0], [0, 0], [0, 1], [0, 0]]
    assert presses[1].time - presses[0].time == pytest.approx(0.15, abs=DT)
    twists = [o for o in outputs if o.twist is not None]
    # Moving starts a reaction time after the start press is released ...
    assert twists[0].time - presses[1].time == pytest.approx(0.3, abs=DT)
    # ... ends with one zero message after letting go, and only then comes the stop press.
    assert not np.any(twists[-1].axes)
    assert sum(not np.any(o.axes) for o in twists) == 1
    assert twists[-1].time < presses[2].time
    assert all(o.buttons == [0, 0] for o in twists)

    decoder = ButtonGestures()
    gestures = [g for g in (decoder.update(o.buttons) for o in outputs) if g]
    assert gestures == ['start', 'stop']


def test_a_stuck_demonstration_is_discarded():
    _, operator = make_operator(timeout_s=2.0)
    outputs, _ = demonstrate(operator, 0, freeze=True)
    assert operator.state == op.STATE_FAILED
    decoder = ButtonGestures()
    gestures = [g for g in (decoder.update(o.buttons) for o in outputs) if g]
    assert gestures == ['start', 'discard']


def test_routes_follow_the_teacher_plan():
    scenario, operator = make_operator()
    routes = []
    for index in range(2):
        demonstrate(operator, index)
        routes.append(operator.route)
    assert sorted(routes) == ['left', 'right']
    plan = ScriptedTeacher(scenario, seed=0, n_demonstrations=2).route_plan(0)
    assert routes == plan


def test_sequence_is_enforced():
    _, operator = make_operator()
    with pytest.raises(UmanipError, match='go'):
        operator.go(0.0)
    operator.begin(0)
    operator.go(0.0)
    with pytest.raises(UmanipError, match='begin'):
        operator.begin(1)


# ------------------------------------------------------------------------------------------------
# The demonstration cycle of the scripted_teacher node

MS = 1_000_000


def make_cycle(**kwargs):
    lines = []
    cycle = op.scripted_cycle(load_scenario('one_obstacle'), seed=0, demonstrations=2,
                              log=lambda level, line: lines.append((level, line)), **kwargs)
    return cycle, lines


def test_the_cycle_refuses_a_3d_scenario():
    # It steers on the flange's (x, y) and resets the arm through the planar simulator.
    with pytest.raises(ConfigError, match=r"'over_or_around' is 3-D .*; the scripted teacher "
                                          'on a robot'):
        op.scripted_cycle(load_scenario('over_or_around'))


def test_cycle_resets_through_the_simulator_then_waits_for_the_pose():
    cycle, lines = make_cycle(simulator='/sim', settle_timeout=5.0)
    assert cycle.status(0)['state'] == op.STATE_IDLE and cycle.status(MS) is None
    cycle.pose(0, [0.5, 0.2])
    index, route = cycle.start(MS)
    assert index == 0 and cycle.busy and cycle.phase == op.STATE_RESETTING
    with pytest.raises(UmanipError, match='resetting'):
        cycle.start(2 * MS)
    assert cycle.poll(2 * MS, reset_ready=False)[1] is False   # no simulator yet
    assert cycle.poll(3 * MS, reset_ready=True)[1] is True     # ask for the reset once
    assert cycle.poll(4 * MS, reset_ready=True)[1] is False
    cycle.reset_done(5 * MS)
    assert cycle.phase == op.STATE_SETTLING
    cycle.poll(6 * MS)
    assert cycle.phase == op.STATE_SETTLING                    # the old pose does not count
    cycle.pose(7 * MS, cycle.operator.start_xy)
    cycle.poll(8 * MS)
    assert cycle.operator.state == op.STATE_STARTING and cycle.phase == op.STATE_STARTING
    assert cycle.status(8 * MS)['route'] == route
    assert lines[0][0] == 'info' and 'demonstration 0' in lines[0][1]


def test_cycle_without_a_simulator_or_reset_starts_where_the_arm_is():
    cycle, lines = make_cycle(simulator='/sim', settle_timeout=0.5)
    cycle.pose(0, [0.5, 0.2])
    cycle.start(0)
    cycle.poll(int(0.4e9))
    assert cycle.phase == op.STATE_RESETTING
    cycle.poll(int(0.6e9))                      # nobody answered: start from where it is
    assert cycle.operator.state == op.STATE_STARTING
    assert lines[-1][0] == 'warn' and 'no simulator at /sim' in lines[-1][1]
    cycle, lines = make_cycle(simulator=None)
    cycle.pose(0, [0.5, 0.2])
    cycle.start(0)
    assert cycle.phase == op.STATE_SETTLING
    cycle.poll(MS)
    assert cycle.operator.state == op.STATE_STARTING


def test_cycle_presses_start_only_once_somebody_listens():
    # A press before the relay's subscription has matched is lost: the teacher waits at the
    # start until its topics are heard, and after listen_timeout starts anyway, saying so.
    cycle, lines = make_cycle(simulator=None, listen_timeout=2.0)
    cycle.pose(0, [0.5, 0.2])
    cycle.start(0)
    cycle.poll(MS, heard=False)
    cycle.poll(int(1.5e9), heard=False)
    assert cycle.phase == op.STATE_SETTLING and cycle.operator.state == op.STATE_READY
    cycle.poll(int(1.6e9), heard=True)
    assert cycle.operator.state == op.STATE_STARTING
    assert not [line for level, line in lines if level == 'warn']
    cycle, lines = make_cycle(simulator=None, listen_timeout=2.0)
    cycle.pose(0, [0.5, 0.2])
    cycle.start(int(1e9))
    cycle.poll(int(2e9), heard=False)            # the wait starts at the start point
    cycle.poll(int(3.9e9), heard=False)
    assert cycle.operator.state == op.STATE_READY
    cycle.poll(int(4.1e9), heard=False)
    assert cycle.operator.state == op.STATE_STARTING
    assert lines[-1][0] == 'warn' and 'nobody has listened to the space mouse for 2.1 s' in \
        lines[-1][1] and 'may not be recorded' in lines[-1][1]


def test_cycle_autostarts_its_demonstrations_after_a_pause():
    cycle, _ = make_cycle(autostart=True, pause_s=1.0)
    assert cycle.remaining == 2
    cycle.poll(0)
    assert not cycle.busy                                      # no pose yet
    cycle.pose(0, [0.5, 0.2])
    cycle.poll(MS)
    assert cycle.busy and cycle.remaining == 1 and cycle.operator.index == 0
    cycle.operator.state = cycle.phase = op.STATE_DONE         # as if it had finished
    cycle.poll(2 * MS)
    assert cycle.remaining == 1                                # the pause first
    cycle.poll(2 * MS + int(1.0e9))
    assert cycle.remaining == 0 and cycle.operator.index == 1


@pytest.mark.parametrize('kwargs, name', [({'pause_s': 0.0}, 'pause_s'),
                                          ({'first_index': -1}, 'first_index'),
                                          ({'settle_timeout': -1.0}, 'settle_timeout'),
                                          ({'listen_timeout': 0.0}, 'listen_timeout')])
def test_cycle_checks_its_parameters(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        make_cycle(**kwargs)
