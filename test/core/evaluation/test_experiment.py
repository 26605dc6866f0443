"""The offline experiment: every policy evaluated, the table, bags with the arm's orientation."""

import numpy as np
from scipy.spatial.transform import Rotation

from umanip_ros.core.curation.params import CurationParams
from umanip_ros.core.data import bag_reader
from umanip_ros.core.data.schema import TOOL_DOWN_QUAT
from umanip_ros.core.evaluation.experiment import run_scenario, write_demonstration_bags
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
