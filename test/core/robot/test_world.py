"""The pybullet simulator: twist tracking, the plane, limits, timeout, contacts, reset, speed."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from umanip_ros.core.errors import ConfigError, DataError
from umanip_ros.core.robot import iiwa7
from umanip_ros.core.robot.control import TaskCommand
from umanip_ros.core.robot.world import (STYLUS_LENGTH, STYLUS_RADIUS, TABLE_GAP, BoxObstacle,
                                         CylinderObstacle, IiwaWorld, obstacles_from_scenario)
from umanip_ros.core.task.scenario import load_scenario

PLANE = 0.30


@pytest.fixture
def make_sim():
    sims = []

    def make(**kwargs):
        kwargs.setdefault('plane_height', PLANE)
        sim = IiwaWorld(**kwargs)
        sims.append(sim)
        return sim

    yield make
    for sim in sims:
        sim.close()


def tilt_deg(sim):
    """Angle between the tool's orientation and tool-down, in degrees."""
    rotation = Rotation.from_quat(sim.ee_pose()[1]).as_matrix()
    return np.degrees(np.linalg.norm(iiwa7.orientation_error(rotation, iiwa7.TOOL_DOWN)))


def stream(sim, twist, duration):
    """Send ``twist`` to the driver as it is, at the control rate, for ``duration`` s; the flange
    positions after each cycle, (n, 3)."""
    positions = []
    for _ in range(int(round(duration / sim.control_period))):
        sim.set_twist(twist)
        sim.step()
        positions.append(sim.ee_pose()[0])
    return np.array(positions)


def drive(sim, task_twist, duration, axes=('vx', 'vy')):
    """Drive the arm as the relay and the policy node do: a :class:`TaskCommand` makes every
    command of the base-frame ``task_twist`` and the measured pose (plane and tool held, in the
    driver's frame); the flange positions after each cycle, (n, 3)."""
    sender = TaskCommand(axes=axes, plane_z=sim.plane_height if "vz" not in axes else None,
                         twist_in_tip_frame=sim.controller.twist_in_tip_frame)
    positions = []
    for _ in range(int(round(duration / sim.control_period))):
        t_ns = int(round(sim.time * 1e9))
        sender.pose(t_ns, np.concatenate(sim.ee_pose()))
        sim.set_twist(sender.command(t_ns, task_twist)[0])
        sim.step()
        positions.append(sim.ee_pose()[0])
    return np.array(positions)


def driver_motion(sim, twist):
    """The flange velocity (6,) the driver's arithmetic makes of ``twist`` at the arm's q: the
    damped pseudo-inverse times the Jacobian, from the numpy model."""
    q = sim.joint_positions()
    _, _, jac = iiwa7.kinematics(q)
    return jac @ sim.controller.joint_velocity(q, twist)


def test_stylus_constants_match_the_urdf():
    stylus = ET.parse(iiwa7.urdf_path()).getroot().find("link[@name='tool_stylus']")
    cylinder = stylus.find('collision/geometry/cylinder')
    assert float(cylinder.get('radius')) == STYLUS_RADIUS
    assert float(cylinder.get('length')) == STYLUS_LENGTH
    # Along the flange's normal, from the flange outwards.
    assert stylus.find('collision/origin').get('xyz').split() == ['0', '0', str(STYLUS_LENGTH / 2)]


def test_starts_at_rest_tool_down_at_the_start_point(make_sim):
    sim = make_sim(start_xy=(0.50, 0.10))
    position, _ = sim.ee_pose()
    np.testing.assert_allclose(position, [0.50, 0.10, PLANE], atol=2e-3)
    assert tilt_deg(sim) < 0.1
    np.testing.assert_allclose(sim.joint_velocities(), 0.0, atol=1e-9)
    assert sim.time == 0.0
    assert sim.contacts() == [] and not sim.in_contact()
    # The flange pose agrees with the numpy model of the same joint positions.
    np.testing.assert_allclose(iiwa7.forward_kinematics(sim.joint_positions())[0], position,
                               atol=1e-6)


def test_with_a_sender_the_arm_moves_as_the_driver_computes_and_keeps_the_plane(make_sim):
    sim = make_sim(start_xy=(0.50, -0.05))
    command = np.array([0.06, 0.04, 0.0, 0.0, 0.0, 0.0])
    positions = drive(sim, command, 1.5)
    velocity = np.diff(positions, axis=0) / sim.control_period
    # Once the hold has settled, the flange moves as the driver's damped pseudo-inverse says:
    # slower than commanded and a little off its direction, like the real arm.
    lin, _ = sim.ee_velocity()
    expected = driver_motion(sim, sim.commanded_twist())[:3]
    np.testing.assert_allclose(lin, expected, atol=0.004)
    speed = np.linalg.norm(velocity[30:, :2], axis=1)
    assert np.all((speed > 0.3 * 0.072) & (speed < 0.072))
    heading = velocity[30:, :2] @ command[:2] / speed / np.linalg.norm(command[:2])
    assert heading.min() > np.cos(np.radians(30.0))
    # The sender holds the plane and the tool pointing down.
    assert np.abs(positions[:, 2] - PLANE).max() < 3e-3
    assert tilt_deg(sim) < 1.0


def test_the_driver_reads_the_twist_in_the_flange_frame_by_default(make_sim):
    # Tool down (180 degrees about y): a base-frame command sent as it is goes along -x.
    tip = make_sim(start_xy=(0.55, 0.0))
    base = make_sim(start_xy=(0.55, 0.0), twist_in_tip_frame=False)
    command = [0.05, 0.03, 0.0, 0.0, 0.0, 0.0]
    moved_tip = stream(tip, command, 0.5)[-1]
    moved_base = stream(base, command, 0.5)[-1]
    start = np.array([0.55, 0.0])
    assert moved_tip[0] - start[0] < -0.005 and moved_tip[1] - start[1] > 0.005
    assert moved_base[0] - start[0] > 0.005 and moved_base[1] - start[1] > 0.005
    np.testing.assert_allclose(tip.ee_velocity()[0], driver_motion(tip, command)[:3],
                               atol=0.004)


def test_nothing_holds_the_height_or_the_orientation_but_a_kinder_option(make_sim):
    # The driver integrates the pseudo-inverse only: a planar command sent as it is lets the
    # flange leave the plane (the damping couples x and z) and tilt.
    faithful = make_sim(start_xy=(0.62, 0.0), twist_in_tip_frame=False)
    positions = stream(faithful, [0.06, 0.0, 0.0, 0.0, 0.0, 0.0], 2.0)
    assert np.abs(positions[:, 2] - PLANE).max() > 0.005
    assert tilt_deg(faithful) > 0.2
    kind = make_sim(start_xy=(0.62, 0.0), twist_in_tip_frame=False, hold_plane=True,
                    damping=0.02)
    positions = stream(kind, [0.0, 0.05, 0.08, 0.0, 0.0, 0.1], 1.0)
    assert np.abs(positions[:, 2] - PLANE).max() < 3e-3
    assert tilt_deg(kind) < 1.0
    assert positions[-1, 1] - positions[0, 1] == pytest.approx(0.05 * 0.99, rel=0.1)


def test_the_twist_is_not_clamped_unless_asked(make_sim):
    fast = [0.3, 0.0, 0.0, 0.0, 0.0, 0.4]
    faithful = make_sim(twist_in_tip_frame=False)
    faithful.set_twist(fast)
    np.testing.assert_array_equal(faithful.commanded_twist(), fast)
    positions = stream(faithful, [0.3, 0.0, 0.0, 0.0, 0.0, 0.0], 0.3)
    assert np.linalg.norm(positions[-1] - positions[-2]) / faithful.control_period > 0.1
    clamped = make_sim(twist_in_tip_frame=False, clamp=True, max_linear=0.05)
    clamped.set_twist([0.3, 0.3, 0.0, 0.0, 0.0, 0.4])
    np.testing.assert_allclose(clamped.commanded_twist()[:2], [0.05 / np.sqrt(2)] * 2)
    assert np.linalg.norm(clamped.commanded_twist()[3:]) == pytest.approx(0.1)


def test_the_current_driver_zeroes_the_velocity_after_the_command_timeout(make_sim):
    sim = make_sim(twist_in_tip_frame=False)
    stream(sim, [0.08, 0.0, 0.0, 0.0, 0.0, 0.0], 0.5)
    last, moving = sim.time, np.linalg.norm(sim.ee_velocity()[0])
    speeds = []
    while sim.time < last + 0.4:
        sim.step()
        speeds.append((sim.time - last, np.linalg.norm(sim.ee_velocity()[0])))
    speeds = np.array(speeds)
    # The last command holds for command_timeout (0.2 s) ...
    holding = speeds[speeds[:, 0] < 0.19, 1]
    np.testing.assert_allclose(holding, moving, rtol=0.05)
    # ... and the arm is still within 0.3 s of it.
    assert speeds[speeds[:, 0] >= 0.3, 1].max() < 1e-3
    assert np.abs(sim.joint_velocities()).max() < 0.01
    assert np.array_equal(sim.commanded_twist(), np.zeros(6))
    # A new command moves it again.
    assert sim.controller_active
    positions = stream(sim, [0.08, 0.0, 0.0, 0.0, 0.0, 0.0], 0.2)
    assert positions[-1, 0] - positions[0, 0] > 0.005


def test_an_older_driver_stops_its_controller_after_the_timeout(make_sim):
    sim = make_sim(twist_in_tip_frame=False, timeout_action='stop')
    sim.step(50)
    assert sim.controller_active            # no command yet: nothing to time out
    stream(sim, [0.05, 0.0, 0.0, 0.0, 0.0, 0.0], 0.3)
    sim.step(25)
    assert not sim.controller_active
    before = sim.ee_pose()[0]
    stream(sim, [0.05, 0.0, 0.0, 0.0, 0.0, 0.0], 0.5)   # ignored: the controller is stopped
    assert np.linalg.norm(sim.ee_pose()[0] - before) < 1e-4
    sim.restart_controller()
    positions = stream(sim, [0.05, 0.0, 0.0, 0.0, 0.0, 0.0], 0.3)
    assert positions[-1, 0] - before[0] > 0.003
    sim.step(25)
    assert not sim.controller_active
    sim.reset((0.55, 0.0))                  # a reset restarts it too
    assert sim.controller_active


def test_a_stale_stamp_is_ignored(make_sim):
    sim = make_sim()
    sim.step(50)
    sim.set_twist([0.05, 0.0, 0.0, 0.0, 0.0, 0.0], t=sim.time - 0.5)
    assert np.array_equal(sim.commanded_twist(), np.zeros(6))
    before = sim.ee_pose()[0]
    sim.step(20)
    assert np.linalg.norm(sim.ee_pose()[0] - before) < 1e-4


def test_joint_limits_are_never_exceeded(make_sim):
    # Towards the base the elbow (A4) runs into its limit; outwards the arm stretches.
    sim = make_sim(start_xy=(0.50, 0.0))
    limit = iiwa7.POSITION_LIMITS - iiwa7.JOINT_MARGIN + 1e-3
    worst_q, worst_dq = 0.0, 0.0
    for twist in ([-0.1, 0.0], [0.1, 0.05]):
        for _ in range(60):
            drive(sim, [*twist, 0.0, 0.0, 0.0, 0.0], 0.1)
            worst_q = max(worst_q, np.max(np.abs(sim.joint_positions()) / limit))
            worst_dq = max(worst_dq,
                           np.max(np.abs(sim.joint_velocities()) / iiwa7.VELOCITY_LIMITS))
        if twist[0] < 0:
            # It did reach the elbow limit (and stopped there rather than passing it).
            assert abs(sim.joint_positions()[3]) == pytest.approx(limit[3], abs=0.01)
            assert np.linalg.norm(sim.ee_velocity()[0]) < 0.01
    assert worst_q <= 1.0
    assert worst_dq <= 1.0


def test_driving_into_an_obstacle_reports_contact_and_stops(make_sim):
    box = BoxObstacle(center=(0.42, 0.0), half_extent=(0.03, 0.10))
    disc = CylinderObstacle(center=(0.55, 0.15), radius=0.03)
    sim = make_sim(obstacles=[box, disc], start_xy=(0.55, 0.0))
    assert not sim.in_contact()
    first, after = None, 0
    for i in range(300):
        drive(sim, [-0.1, 0.0, 0.0, 0.0, 0.0, 0.0], 0.01)
        if sim.in_contact() and first is None:
            first = sim.ee_pose()[0]
        after += first is not None
        if after == 20:     # pushing on for 0.2 s
            break
    assert first is not None
    # The stylus touches the box's face: the flange axis is one stylus radius from it.
    assert first[0] - (0.42 + 0.03) == pytest.approx(STYLUS_RADIUS, abs=3e-3)
    contacts = sim.contacts()
    assert {(c.link, c.body) for c in contacts} == {('tool_stylus', 'obstacle_0')}
    assert sim.in_contact({'obstacle_0'}) and not sim.in_contact({'table'})
    # It is held there: no pushing through.
    assert sim.ee_pose()[0][0] > 0.42 + 0.03
    sim.reset((0.55, 0.0))
    assert not sim.in_contact()
    drive(sim, [0.0, 0.1, 0.0, 0.0, 0.0, 0.0], 1.5)
    assert {c.body for c in sim.contacts()} == {'obstacle_1'}


def test_the_table_lies_below_the_plane(make_sim):
    sim = make_sim()
    for _ in range(200):
        drive(sim, [0.0, 0.0, -0.1, 0.0, 0.0, 0.0], 0.01, axes=('vz',))
        if sim.in_contact():
            break
    assert {c.body for c in sim.contacts()} == {'table'}
    # The stylus tip meets the table top.
    assert sim.ee_pose()[0][2] == pytest.approx(PLANE - TABLE_GAP + STYLUS_LENGTH, abs=3e-3)


def test_reset_puts_the_flange_at_rest_on_the_plane_point(make_sim):
    sim = make_sim()
    drive(sim, [0.07, 0.07, 0.0, 0.0, 0.0, 0.0], 1.0)
    t = sim.time
    sim.set_twist([-0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    sim.reset((0.45, -0.15))
    np.testing.assert_allclose(sim.ee_pose()[0], [0.45, -0.15, PLANE], atol=2e-3)
    np.testing.assert_allclose(sim.joint_velocities(), 0.0, atol=1e-9)
    assert sim.time == t
    # A reset clears the command in force.
    sim.step(10)
    np.testing.assert_allclose(sim.ee_pose()[0], [0.45, -0.15, PLANE], atol=2e-3)
    with pytest.raises(ConfigError, match='not reachable'):
        sim.reset((0.95, 0.0))


def test_same_commands_same_trajectory_and_sims_do_not_interfere(make_sim):
    rng = np.random.default_rng(0)
    commands = rng.uniform(-0.1, 0.1, (150, 2))
    a, b = make_sim(), make_sim()
    other = make_sim(obstacles=[BoxObstacle((0.5, 0.0), (0.02, 0.02))])
    qa, qb = [], []
    for v in commands:
        a.set_twist([*v, 0.0, 0.0, 0.0, 0.0])
        a.step()
        other.set_twist([-v[0], v[1], 0.0, 0.0, 0.0, 0.0])
        other.step()
        qa.append(a.joint_positions())
    for v in commands:
        b.set_twist([*v, 0.0, 0.0, 0.0, 0.0])
        b.step()
        qb.append(b.joint_positions())
    assert np.array_equal(np.array(qa), np.array(qb))
    assert np.abs(np.array(qa)[-1] - np.array(qa)[0]).max() > 0.01


def test_from_scenario_builds_its_obstacles_in_metres(make_sim):
    scenario = load_scenario('one_obstacle')
    (box,) = obstacles_from_scenario(scenario)
    ob = scenario.obstacles[0]
    np.testing.assert_allclose(box.center, scenario.to_plane(ob.center))
    np.testing.assert_allclose(box.half_extent, np.asarray(ob.half_extent) * scenario.plane.scale)
    sim = IiwaWorld.from_scenario(scenario)
    try:
        assert sim.plane_height == scenario.height
        np.testing.assert_allclose(sim.ee_pose()[0][:2], scenario.start_center_m, atol=2e-3)
        # Drive at the box: contact comes one stylus radius before the scenario's obstacle.
        start = sim.ee_pose()[0][:2]
        direction = scenario.to_plane(ob.center) - start
        direction /= np.linalg.norm(direction)
        for _ in range(1200):
            drive(sim, [*(0.1 * direction), 0.0, 0.0, 0.0, 0.0], 0.01)
            if sim.in_contact():
                break
        assert sim.in_contact({'obstacle_0'})
        distance = scenario.signed_distance(sim.ee_pose()[0][:2])
        assert distance == pytest.approx(STYLUS_RADIUS, abs=3e-3)
    finally:
        sim.close()


def test_a_3d_scenario_is_refused():
    with pytest.raises(ConfigError, match=r"'over_or_around' is 3-D .*; the simulator "
                                          r'\(IiwaWorld, iiwa_sim\) supports planar'):
        IiwaWorld.from_scenario('over_or_around')


def test_bad_arguments_raise(make_sim):
    with pytest.raises(ConfigError, match='control_period'):
        IiwaWorld(time_step=0.003, control_period=0.01)
    with pytest.raises(ConfigError, match='max_linear'):
        IiwaWorld(max_linear=0.0)
    with pytest.raises(ConfigError, match='timeout_action'):
        IiwaWorld(timeout_action='explode')
    sim = make_sim()
    with pytest.raises(DataError, match='twist'):
        sim.set_twist([0.1, 0.0])
