"""The offline experiment: every policy evaluated, the table, bags with the arm's orientation."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from umanip_ros.core.curation.params import CurationParams
from umanip_ros.core.data import bag_reader
from umanip_ros.core.data.schema import TOOL_DOWN_QUAT
from umanip_ros.core.errors import ConfigError
from umanip_ros.core.evaluation.experiment import (
    point_mass_params, run_scenario, write_demonstration_bags)
from umanip_ros.core.evaluation.results import format_results
from umanip_ros.core.robot import iiwa7
from umanip_ros.core.robot.world import IiwaWorld
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.teleop.teacher import generate_demonstrations

SMALL = dict(uncertainty_steps=300, policy_steps=300)


def _same_orientation(q1, q2):
    """Whether two (x, y, z, w) quaternions are one orientation (q and -q are)."""
    return abs(float(np.dot(q1, q2))) > 1 - 1e-6


def test_offline_bags_hold_the_orientation_the_simulated_arm_measures(tmp_path):
    scenario = load_scenario('one_obstacle')
    demos = generate_demonstrations(scenario, n=1, seed=0)
    (bag,) = write_demonstration_bags(demos, scenario, tmp_path / 'session')
    streams = bag_reader.read_bag(bag)
    with IiwaWorld.from_scenario(scenario) as world:
        world.set_twist([0.05, 0.03, 0.0, 0.0, 0.0, 0.0])
        world.step(50)
        _, measured = world.ee_pose()
        _, fk = iiwa7.forward_kinematics(world.joint_positions())
    for q in streams.poses[:, 3:]:
        assert _same_orientation(q, measured), (q, measured)
    assert _same_orientation(fk, measured) and _same_orientation(TOOL_DOWN_QUAT, measured)
    # The tool points down: lbr_link_ee's z axis along -z of lbr_link_0.
    z_axis = Rotation.from_quat(measured).apply([0.0, 0.0, 1.0])
    np.testing.assert_allclose(z_axis, [0.0, 0.0, -1.0], atol=1e-3)


def test_offline_experiment_runs_every_policy(tmp_path):
    entry = run_scenario(load_scenario('one_obstacle'), tmp_path / 'x', n_demos=4, n_trials=3,
                         params=CurationParams(**SMALL))
    assert set(entry['policies']) == {'raw', 'paper', 'curated', 'mdn'}
    for r in entry['policies'].values():
        assert r['trials'] == 3 and r['successes'] + r['collisions'] + r['timeouts'] == 3
    assert (tmp_path / 'x' / 'trials.png').is_file()
    table = format_results({'scenarios': {'one_obstacle': entry}})
    assert 'curated' in table and '60%' in table


def test_offline_bags_hold_the_height_of_a_3d_scenario(tmp_path):
    for name, fields in (('over_or_around', ('x', 'y', 'z')), ('one_obstacle', ('x', 'y'))):
        scenario = load_scenario(name)
        demos = generate_demonstrations(scenario, n=2, seed=1)
        bags = write_demonstration_bags(demos, scenario, tmp_path / name)
        actions = tuple(f'v{f}' for f in fields)
        data = bag_reader.read_dataset(bags, state_names=('x', 'y', 'z'),
                                       action_names=('vx', 'vy', 'vz'))
        # The last command of each demonstration is zero (letting go): not a sample.
        expected = np.concatenate([d.positions[:-1] for d in demos])
        np.testing.assert_allclose(data.states[:, :len(fields)], expected, atol=1e-9)
        np.testing.assert_allclose(data.actions[:, :len(actions)],
                                   np.concatenate([d.velocities[:-1] for d in demos]))
        if len(fields) == 2:
            np.testing.assert_allclose(data.states[:, 2], scenario.height)
            np.testing.assert_allclose(data.actions[:, 2], 0.0)
        else:
            assert data.states[:, 2].max() > scenario.height + 0.07     # over the box


def test_the_point_mass_fixes_state_and_action():
    tall, flat = load_scenario('over_or_around'), load_scenario('one_obstacle')
    p = point_mass_params(CurationParams(**SMALL), tall)
    assert p.state_names == ['x', 'y', 'z'] and p.action_names == ['vx', 'vy', 'vz']
    assert p.policy_steps == 300
    assert point_mass_params(p, tall) == p
    assert point_mass_params(CurationParams(), flat) == CurationParams()
    with pytest.raises(ConfigError, match=r"state_names: the point mass of scenario "
                                          r"'one_obstacle' has the fields \['x', 'y'\], got "
                                          r"\['x', 'y', 'z'\]"):
        point_mass_params(p, flat)


def test_offline_experiment_in_3d(tmp_path):
    entry = run_scenario(load_scenario('over_or_around'), tmp_path / 'x', n_demos=4,
                         n_trials=2, params=CurationParams(**SMALL))
    for r in entry['policies'].values():
        assert r['trials'] == 2 and np.array(r['starts']).shape == (2, 3)
    assert (tmp_path / 'x' / 'trials.png').is_file()
    report = json.loads((tmp_path / 'x' / 'curated_consistent' / 'report.json').read_text())
    assert report['parameters']['state_names'] == ['x', 'y', 'z']
