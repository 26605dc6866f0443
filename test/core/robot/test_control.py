"""Both sides of the driver's twist interface without ROS: the senders' TaskCommand (hold, clamp,
driver frame), the policy controller, and the driver's own arithmetic (TwistController)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from umanip_ros.core.data.schema import TOOL_DOWN_QUAT
from umanip_ros.core.errors import ConfigError, DataError
from umanip_ros.core.robot import iiwa7
from umanip_ros.core.robot.control import (
    clamp_twist, PolicyController, PolicyGate, rotate_twist, status_change, TaskCommand,
    TwistController, Watchdog)

MS = 1_000_000
#: A flange turned 180 degrees about x (the issue's example) and the tool pointing down (180
#: degrees about y, what the arm holds over the table).
ABOUT_X = (1.0, 0.0, 0.0, 0.0)
TOOL_DOWN = TOOL_DOWN_QUAT


def pose(xyz=(0.5, 0.0, 0.3), quat=TOOL_DOWN):
    return [*xyz, *quat]


# ------------------------------------------------------------------------------------------------
# Clamp and watchdog


def test_clamp_keeps_direction_and_limits_each_part():
    v = clamp_twist([0.3, 0.4, 0.0, 0.0, 0.0, 2.0], max_linear=0.1, max_angular=0.5)
    np.testing.assert_allclose(v, [0.06, 0.08, 0.0, 0.0, 0.0, 0.5])
    slow = [0.01, -0.02, 0.0, 0.05, 0.0, 0.0]
    np.testing.assert_array_equal(clamp_twist(slow, 0.1, 0.1), slow)


def test_watchdog_is_stale_before_any_input_after_the_timeout_and_on_a_clock_jump_back():
    dog = Watchdog(0.1)
    assert not dog.fresh(0)
    dog.feed(1000 * MS)
    assert dog.fresh(1000 * MS) and dog.fresh(1100 * MS)
    assert not dog.fresh(1101 * MS)
    assert not dog.fresh(999 * MS)   # the clock went back: stale until the next input
    with pytest.raises(ConfigError, match='timeout'):
        Watchdog(0.0)


# ------------------------------------------------------------------------------------------------
# The driver's frame


def test_the_tip_frame_driver_mirrors_two_axes_of_a_base_frame_command():
    # The example: flange turned 180 degrees about x, a base-frame (0.05, 0.03, 0) moves
    # it along (0.05, -0.03, 0); with the tool down (180 degrees about y) x and z are mirrored.
    driver = TwistController(damping=0.0)
    command = [0.05, 0.03, 0.0, 0.0, 0.0, 0.02]
    about_x = iiwa7.quaternion_to_matrix(ABOUT_X)
    np.testing.assert_allclose(driver.task_velocity(None, about_x, command),
                               [0.05, -0.03, 0.0, 0.0, 0.0, -0.02], atol=1e-15)
    down = iiwa7.quaternion_to_matrix(TOOL_DOWN)
    np.testing.assert_allclose(driver.task_velocity(None, down, command),
                               [-0.05, 0.03, 0.0, 0.0, 0.0, -0.02], atol=1e-15)
    older = TwistController(twist_in_tip_frame=False)
    np.testing.assert_allclose(older.task_velocity(None, down, command), command)


@pytest.mark.parametrize('quat', [ABOUT_X, TOOL_DOWN, (0.1, 0.9, 0.3, 0.2)])
def test_a_sender_in_the_tip_frame_makes_the_driver_move_along_the_base_frame_command(quat):
    sender = TaskCommand(axes=('vx', 'vy', 'vz', 'wx', 'wy', 'wz'), hold_gain=0.0)
    sender.pose(0, pose(quat=quat))
    command = np.array([0.05, 0.03, -0.01, 0.02, 0.0, 0.01])
    sent, status = sender.command(0, command)
    assert status == 'ok'
    driver = TwistController()
    np.testing.assert_allclose(driver.task_velocity(None, sender.rotation, sent), command,
                               atol=1e-15)
    # A base-frame sender in front of the same driver is what the issue saw: mirrored axes.
    base = TaskCommand(axes=sender.axes, hold_gain=0.0, twist_in_tip_frame=False)
    base.pose(0, pose(quat=quat))
    wrong = driver.task_velocity(None, base.rotation, base.command(0, command)[0])
    np.testing.assert_allclose(wrong, rotate_twist(command, sender.rotation.T))
    assert not np.allclose(wrong, command)


# ------------------------------------------------------------------------------------------------
# What the senders hold: the plane and the tool orientation


def test_the_sender_passes_the_task_axes_and_holds_the_height_and_the_tool():
    sender = TaskCommand(axes=('vx', 'vy'), twist_in_tip_frame=False, plane_z=0.30,
                         hold_gain=5.0)
    sender.pose(0, pose((0.5, 0.0, 0.31)))
    sent, status = sender.command(0, [0.04, -0.02, 0.5, 0.3, 0.0, 0.0])
    # vz and the rotation the task does not command are replaced by the hold: 5/s towards 0.30.
    np.testing.assert_allclose(sent, [0.04, -0.02, -0.05, 0.0, 0.0, 0.0], atol=1e-12)
    assert status == 'ok'
    # Tilted by 1 degree about x: the hold turns it back.
    tilt = Rotation.from_rotvec([np.radians(1.0), 0.0, 0.0]) * Rotation.from_quat(TOOL_DOWN)
    sender.pose(MS, pose((0.5, 0.0, 0.30), tilt.as_quat()))
    w = sender.command(MS, np.zeros(6))[0][3:]
    np.testing.assert_allclose(w, [-5.0 * np.radians(1.0), 0.0, 0.0], atol=1e-9)


def test_the_hold_brings_the_pose_back_and_without_a_target_keeps_the_first_pose():
    sender = TaskCommand(axes=('vx',), twist_in_tip_frame=False)
    start = np.array([0.5, 0.1, 0.3])
    sender.pose(0, pose(start))
    np.testing.assert_allclose(sender.target, start)       # y and z kept where they were
    # Integrate what the sender commands from a disturbed pose: it returns there.
    position = start + [0.0, 0.02, -0.01]
    rotation = Rotation.from_rotvec([0.0, 0.05, 0.03]) * Rotation.from_quat(TOOL_DOWN)
    dt = 0.01
    for k in range(200):
        sender.pose(k * 10 * MS, pose(position, rotation.as_quat()))
        v = sender.command(k * 10 * MS, [0.02, 0, 0, 0, 0, 0])[0]
        position = position + v[:3] * dt
        rotation = Rotation.from_rotvec(v[3:] * dt) * rotation
    np.testing.assert_allclose(position[1:], start[1:], atol=1e-4)
    # The first commands were clamped (the hold's share is large there), the rest are not.
    assert position[0] == pytest.approx(start[0] + 0.02 * 2.0, abs=5e-3)
    tilt = Rotation.from_quat(TOOL_DOWN) * rotation.inv()
    assert tilt.magnitude() < 1e-3


def test_every_command_sent_is_clamped_hold_included():
    sender = TaskCommand(max_linear=0.1, max_angular=0.1, twist_in_tip_frame=False, plane_z=0.2)
    sender.pose(0, pose((0.5, 0.0, 0.3), (0.0, 0.9, 0.0, 0.43)))
    sent, status = sender.command(0, [0.3, 0.4, 0.0, 0.0, 0.0, 0.0])
    assert status == 'clamped'
    assert np.linalg.norm(sent[:3]) == pytest.approx(0.1)
    assert np.linalg.norm(sent[3:]) == pytest.approx(0.1)


def test_no_fresh_pose_no_command():
    sender = TaskCommand(pose_timeout_s=0.1)
    assert sender.command(0, [0.05, 0, 0, 0, 0, 0]) == (pytest.approx(np.zeros(6)), 'no pose')
    sender.pose(0, pose())
    assert sender.command(50 * MS, [0.05, 0, 0, 0, 0, 0])[1] == 'ok'
    twist, status = sender.command(101 * MS, [0.05, 0, 0, 0, 0, 0])
    assert status == 'stale' and not twist.any()
    with pytest.raises(DataError, match='finite'):
        sender.pose(200 * MS, [np.nan, 0, 0.3, *TOOL_DOWN])
    assert sender.command(200 * MS, [0.05, 0, 0, 0, 0, 0])[1] == 'no pose'
    with pytest.raises(DataError, match='quaternion'):
        sender.pose(300 * MS, [0.5, 0, 0.3, 0, 0, 0, 0])
    with pytest.raises(ConfigError, match='orientation'):
        TaskCommand(orientation=(0, 0, 0, 0))
    with pytest.raises(ConfigError, match='axes'):
        TaskCommand(axes=('vx', 'spin'))


# ------------------------------------------------------------------------------------------------
# The policy node's logic


class _Fixed:
    """A stand-in policy: action = gain * state, names as the pipeline saves them."""

    state_names_ = ('x', 'y')
    action_names_ = ('vx', 'vy')
    n_features_in_, n_actions_ = 2, 2

    def __init__(self, gain=1.0):
        self.gain = gain

    def predict(self, state):
        return self.gain * np.asarray(state)


def test_policy_controller_maps_names_clamps_and_zeroes_when_stale_or_bad():
    ctl = PolicyController(_Fixed(gain=1.0), max_linear=0.1, max_angular=0.1,
                           pose_timeout_s=0.1, twist_in_tip_frame=False, plane_z=0.3)
    assert ctl.command(0)[1] == 'no pose'
    assert ctl.pose(0, pose((0.03, -0.04, 0.3))) is None
    twist, status = ctl.command(50 * MS)
    np.testing.assert_allclose(twist, [0.03, -0.04, 0, 0, 0, 0], atol=1e-12)
    assert status == 'ok'
    ctl.pose(60 * MS, pose((0.6, 0.8, 0.3)))
    twist, status = ctl.command(70 * MS)
    np.testing.assert_allclose(twist, [0.06, 0.08, 0, 0, 0, 0], atol=1e-12)
    assert status == 'clamped'
    twist, status = ctl.command(161 * MS)
    assert status == 'stale' and not twist.any()
    assert 'finite' in ctl.pose(200 * MS, [float('nan'), 0, 0.3, *TOOL_DOWN])
    assert ctl.command(200 * MS)[1] == 'no pose'
    assert 'frame_id' in ctl.pose(300 * MS, pose(), frame_id='world')


def test_policy_controller_sends_in_the_tip_frame_by_default():
    ctl = PolicyController(_Fixed(gain=0.1), 0.1, 0.1, 0.1)
    ctl.pose(0, pose((0.5, 0.2, 0.3)))
    twist = ctl.command(0)[0]
    # Tool down: the driver reads (-vx, vy, -vz) of what it gets, so the policy's (0.05, 0.02)
    # goes out as (-0.05, 0.02).
    np.testing.assert_allclose(twist, [-0.05, 0.02, 0, 0, 0, 0], atol=1e-12)


def test_policy_controller_reads_other_state_and_action_names():
    class Yz(_Fixed):
        state_names_ = ('y', 'z')
        action_names_ = ('vz', 'wz')

    ctl = PolicyController(Yz(0.1), 1.0, 1.0, 0.1, twist_in_tip_frame=False)
    ctl.pose(0, pose((9.0, 0.2, 0.3)))
    np.testing.assert_allclose(ctl.command(0)[0], [0, 0, 0.02, 0, 0, 0.03], atol=1e-12)

    class Nameless(_Fixed):
        state_names_ = action_names_ = None
        n_features_in_ = 3

    with pytest.raises(ConfigError, match='state_names'):
        PolicyController(Nameless(), 1.0, 1.0, 0.1)

    class Unknown(_Fixed):
        action_names_ = ('vx', 'speed')

    with pytest.raises(ConfigError, match='action_names'):
        PolicyController(Unknown(), 1.0, 1.0, 0.1)


def test_policy_controller_says_what_drives_what():
    ctl = PolicyController(_Fixed(), 0.1, 0.2, 0.1)
    assert ctl.describe('/pose', '/twist') == ('_Fixed from (x, y) of /pose to (vx, vy) of '
                                               '/twist, at most 0.1 m/s and 0.2 rad/s')
    assert ctl.describe().startswith('_Fixed from (x, y) of /lbr/state/pose to (vx, vy) of '
                                     '/lbr/command/twist')


def test_a_status_change_is_logged_once_and_not_between_acting_statuses():
    assert status_change(None, 'ok') == ('info', 'pose received: commanding the robot')
    assert status_change('ok', 'clamped') is None and status_change('clamped', 'ok') is None
    assert status_change('ok', 'ok') is None and status_change('stale', 'stale') is None
    assert status_change('ok', 'stale') == ('warn', 'the pose is stale: sending zero')
    assert status_change('stale', 'no pose') == ('warn', 'no valid pose yet: sending zero')
    assert status_change(None, 'bad action') == (
        'warn', 'the policy gave a non-finite action: sending zero')
    assert status_change('bad action', 'clamped')[0] == 'info'


def _gate(gain=1.0):
    sent = []
    ctl = PolicyController(_Fixed(gain), 1.0, 1.0, 0.1, twist_in_tip_frame=False, plane_z=0.3)
    return PolicyGate(ctl, lambda twist: sent.append(np.array(twist))), sent


def test_the_gate_sends_only_while_enabled_and_a_zero_when_disabled():
    gate, sent = _gate()
    assert gate.pose(0, pose((0.3, 0.2, 0.3))) is None
    assert gate.tick(10 * MS) is None and sent == []      # disabled: nothing goes out
    gate.enable(True)
    assert gate.tick(10 * MS) == ('info', 'pose received: commanding the robot')
    assert gate.tick(20 * MS) is None                     # the same status: no second line
    np.testing.assert_allclose(sent[-1], [0.3, 0.2, 0, 0, 0, 0], atol=1e-12)
    assert gate.tick(200 * MS) == ('warn', 'the pose is stale: sending zero')
    assert not sent[-1].any()
    gate.enable(False)
    assert len(sent) == 4 and not sent[-1].any()          # the zero of the disable
    assert gate.tick(210 * MS) is None and len(sent) == 4


def test_the_gate_swaps_the_model_only_while_disabled():
    gate, sent = _gate(gain=1.0)
    other = PolicyController(_Fixed(gain=0.5), 1.0, 1.0, 0.1, twist_in_tip_frame=False,
                             plane_z=0.3)
    gate.enable(True)
    with pytest.raises(ConfigError, match='disable it'):
        gate.swap(lambda: pytest.fail('built while enabled'))
    gate.enable(False)
    gate.swap(lambda: other)
    assert gate.controller is other
    gate.pose(0, pose((0.4, 0.2, 0.3)))
    gate.enable(True)
    gate.tick(10 * MS)
    np.testing.assert_allclose(sent[-1], [0.2, 0.1, 0, 0, 0, 0], atol=1e-12)


def test_a_disable_is_never_followed_by_a_command_computed_before_it():
    # The input thread ticks while another thread disables: whatever the interleaving, the
    # last twist out is the disable's zero.
    import threading
    for _ in range(20):
        gate, sent = _gate()
        gate.pose(0, pose((0.3, 0.2, 0.3)))
        gate.enable(True)
        stop = threading.Event()

        def ticking():
            while not stop.is_set():
                gate.tick(10 * MS)
        thread = threading.Thread(target=ticking)
        thread.start()
        while len(sent) < 50:
            pass
        gate.enable(False)
        stop.set()
        thread.join()
        assert not sent[-1].any() and sent[-2].any()


# ------------------------------------------------------------------------------------------------
# The driver's arithmetic


def test_the_driver_integrates_the_damped_pseudo_inverse_and_nothing_else():
    q = iiwa7.Q_REST
    _, rotation, jac = iiwa7.kinematics(q)
    twist = np.array([0.05, -0.02, 0.01, 0.0, 0.02, 0.0])
    driver = TwistController(twist_in_tip_frame=False)
    pinv, _ = iiwa7.damped_least_squares(jac, 0.2)
    np.testing.assert_allclose(driver.joint_velocity(q, twist), pinv @ twist, atol=1e-12)
    # The damping slows the arm down and bends the direction: what the real arm does.
    moved = jac @ driver.joint_velocity(q, twist)
    assert np.linalg.norm(moved) < np.linalg.norm(twist)
    # No clamp: a command of 1 m/s is passed on (only the joint velocity limits scale it).
    fast = TwistController(twist_in_tip_frame=False, velocity_fraction=100.0)
    np.testing.assert_allclose(fast.joint_velocity(q, 20 * twist), 20 * (pinv @ twist))
    # Zero twist, zero motion: no hold of height, orientation or posture.
    assert not driver.joint_velocity(q, np.zeros(6)).any()


def test_kinder_options_hold_the_plane_and_the_posture():
    q = iiwa7.inverse_kinematics_plane(np.array([0.5, 0.0]), 0.31)
    position, rotation, jac = iiwa7.kinematics(q)
    kind = TwistController(twist_in_tip_frame=False, plane_height=0.30)
    v = kind.task_velocity(position, rotation, [0.03, 0.01, 0.5, 0.2, 0, 0])
    np.testing.assert_allclose(v[:3], [0.03, 0.01, kind.hold_gain * (0.30 - position[2])])
    np.testing.assert_allclose(v[3:], 0.0, atol=1e-6)    # tool down within the IK's tolerance
    posture = TwistController(twist_in_tip_frame=False, posture_gain=1.0)
    dq = posture.joint_velocity(q, np.zeros(6))
    assert dq.any()
    np.testing.assert_allclose(jac @ dq, 0.0, atol=1e-9)   # in the null space: no task motion
    with pytest.raises(ConfigError, match='damping'):
        TwistController(damping=-1.0)
