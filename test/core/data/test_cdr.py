"""The command's wire format (umanip_ros.core.data.cdr): the bytes rosbags writes, both ways."""

import math
import struct

import numpy as np
import pytest

from umanip_ros.core.data import cdr
from umanip_ros.core.data.schema import COMMAND_TYPE, typestore
from umanip_ros.core.errors import DataError

TWISTS = [(0.0,) * 6, (0.1, -0.2, 0.3, -0.4, 0.5, -0.6), (1e300, -1e-300, math.pi, 0.0, -0.0, 7.0)]


def _rosbags_cdr(v):
    ts = typestore()
    vector3 = ts.types['geometry_msgs/msg/Vector3']
    msg = ts.types[COMMAND_TYPE](linear=vector3(x=v[0], y=v[1], z=v[2]),
                                 angular=vector3(x=v[3], y=v[4], z=v[5]))
    return bytes(ts.serialize_cdr(msg, COMMAND_TYPE))


@pytest.mark.parametrize('v', TWISTS)
def test_a_twist_packs_to_the_bytes_rosbags_writes_and_back(v):
    data = cdr.twist_to_cdr(v)
    assert data == _rosbags_cdr(v)
    assert len(data) == cdr.TWIST_CDR_SIZE
    assert cdr.twist_from_cdr(data) == v
    assert cdr.twist_from_cdr(bytearray(data) + b'\0' * 4) == v    # padded by the writer


@pytest.mark.parametrize('header', [cdr.CDR_BE, cdr.CDR2_BE, cdr.CDR2_LE])
def test_big_endian_and_plain_xcdr2_are_read_too(header):
    v = TWISTS[1]
    order = '>' if header in (cdr.CDR_BE, cdr.CDR2_BE) else '<'
    assert cdr.twist_from_cdr(header + struct.pack(order + '6d', *v)) == v


@pytest.mark.parametrize('data', [b'', b'\x00\x01\x00\x00' + b'\0' * 40,
                                  b'\x00\x03\x00\x00' + b'\0' * 48,      # a parameter list
                                  b'\x00\x01\x00\x00' + b'\0' * 60])
def test_anything_else_is_refused_for_the_general_deserializer(data):
    with pytest.raises(DataError, match='not a plain CDR Twist'):
        cdr.twist_from_cdr(data)


def _pose_cdr(frame_id, v, little_endian=True):
    ts = typestore()
    t = ts.types
    stamp = t['builtin_interfaces/msg/Time'](sec=12, nanosec=34)
    position = t['geometry_msgs/msg/Point'](x=v[0], y=v[1], z=v[2])
    orientation = t['geometry_msgs/msg/Quaternion'](x=v[3], y=v[4], z=v[5], w=v[6])
    msg = t['geometry_msgs/msg/PoseStamped'](
        header=t['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id),
        pose=t['geometry_msgs/msg/Pose'](position=position, orientation=orientation))
    return bytes(ts.serialize_cdr(msg, 'geometry_msgs/msg/PoseStamped',
                                  little_endian=little_endian))


POSE = (0.5, -0.25, 0.3, 0.0, 1.0, 0.0, 1e-300)


@pytest.mark.parametrize('frame_id', ['', 'a', 'lbr_link_0', 'lbr_link_0x', 'abcdefgh', 'é1'])
@pytest.mark.parametrize('little_endian', [True, False])
def test_a_pose_is_read_from_the_bytes_rosbags_writes_whatever_the_frame_ids_padding(
        frame_id, little_endian):
    data = _pose_cdr(frame_id, POSE, little_endian)
    assert cdr.pose_stamped_from_cdr(data) == (frame_id, POSE)


@pytest.mark.parametrize('little_endian', [True, False])
def test_the_stamp_is_read_from_the_header_of_the_bytes(little_endian):
    data = _pose_cdr('lbr_link_0', POSE, little_endian)
    assert cdr.stamp_ns_from_cdr(data) == 12 * 1_000_000_000 + 34
    late = cdr.CDR2_LE + struct.pack('<iI', -3, 999_999_999) + b'\0' * 4
    assert cdr.stamp_ns_from_cdr(late) == -3 * 1_000_000_000 + 999_999_999
    for bad in (b'', cdr.CDR_LE + b'\0' * 7, b'\x00\x03\x00\x00' + b'\0' * 60):
        with pytest.raises(DataError, match='not a plain CDR message with a header'):
            cdr.stamp_ns_from_cdr(bad)


def test_a_pose_in_plain_xcdr2_is_read_with_its_4_byte_alignment():
    body = struct.pack('<iII', 12, 34, 2) + b'a\0'      # 14 bytes: the pose starts at 16
    data = cdr.CDR2_LE + body + b'\0' * 2 + struct.pack('<7d', *POSE)
    assert cdr.pose_stamped_from_cdr(data) == ('a', POSE)
    body = struct.pack('<iII', 12, 34, 4) + b'abc\0'    # 16 bytes: 4-aligned, 8-aligned too
    assert cdr.pose_stamped_from_cdr(cdr.CDR2_LE + body + struct.pack('<7d', *POSE))[1] == POSE


@pytest.mark.parametrize('data', [
    b'', b'\x00\x03\x00\x00' + b'\0' * 80,                  # a parameter list
    _pose_cdr('lbr_link_0', POSE)[:-1],                     # cut short
    b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 1000) + b'\0' * 64,    # frame id too long
    b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 3) + b'abc' + b'\0' * 61,  # no NUL
    b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 3) + b'\xff\xfe\0' + b'\0' * 61])
def test_anything_but_a_plain_pose_is_refused_for_the_general_deserializer(data):
    with pytest.raises(DataError, match='not a plain CDR PoseStamped'):
        cdr.pose_stamped_from_cdr(data)


@pytest.mark.parametrize('values', [[1.0, 2.0, 3.0], (1, 2, 3), np.array([1.0, 2.0, 3.0])])
def test_finite_floats_gives_a_list_of_floats(values):
    assert cdr.finite_floats(values, 3, 'v') == [1.0, 2.0, 3.0]


@pytest.mark.parametrize('values', [[1.0, 2.0], [1.0, float('nan'), 3.0], ['a', 'b', 'c'],
                                    [1.0, None, 3.0], [[1.0], [2.0, 3.0]], None,
                                    (1.0, float('inf'), 3.0)])
def test_finite_floats_refuses_anything_but_finite_numbers_with_a_data_error(values):
    with pytest.raises(DataError, match='v: expected 3 finite numbers'):
        cdr.finite_floats(values, 3, 'v')


def _joint_state_cdr(names, positions, frame_id, little_endian=True):
    ts = typestore()
    t = ts.types
    msg = t['sensor_msgs/msg/JointState'](
        header=t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=7, nanosec=8),
                                        frame_id=frame_id),
        name=list(names), position=np.array(positions, dtype=np.float64),
        velocity=np.array(positions, dtype=np.float64) * 2, effort=np.array([], dtype=np.float64))
    return bytes(ts.serialize_cdr(msg, 'sensor_msgs/msg/JointState', little_endian=little_endian))


@pytest.mark.parametrize('names', [[f'lbr_A{i}' for i in range(1, 8)], [], ['a'], ['ab', 'cdefg']])
@pytest.mark.parametrize('frame_id', ['', 'b', 'world'])
@pytest.mark.parametrize('little_endian', [True, False])
def test_a_joint_state_is_read_from_the_bytes_rosbags_writes(names, frame_id, little_endian):
    positions = [0.1 * (k + 1) for k in range(len(names))]
    data = _joint_state_cdr(names, positions, frame_id, little_endian)
    assert cdr.joint_state_from_cdr(data) == (7_000_000_008, names, tuple(positions))


def test_a_joint_state_that_is_not_plain_xcdr1_or_ends_early_is_refused():
    data = _joint_state_cdr(['lbr_A1', 'lbr_A2'], [0.1, 0.2], 'world')
    for bad in (cdr.CDR2_LE + data[4:], data[:30], data[:-40], b''):
        with pytest.raises(DataError, match='not a plain XCDR1 JointState'):
            cdr.joint_state_from_cdr(bad)
    unterminated = bytearray(data)
    unterminated[data.index(b'lbr_A1') + 6] = ord('x')     # the NUL after the first name
    with pytest.raises(DataError, match='not a plain XCDR1 JointState'):
        cdr.joint_state_from_cdr(bytes(unterminated))


@pytest.mark.parametrize('frame_id', ['', 'a', 'lbr_link_0', 'abcdefgh', 'é1'])
def test_a_pose_packs_to_bytes_that_read_back_as_rosbags_reads_them(frame_id):
    data = cdr.pose_stamped_to_cdr(12_000_000_034, frame_id, POSE)
    msg = typestore().deserialize_cdr(data, 'geometry_msgs/msg/PoseStamped')
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 34)
    assert msg.header.frame_id == frame_id
    p, q = msg.pose.position, msg.pose.orientation
    assert (p.x, p.y, p.z, q.x, q.y, q.z, q.w) == POSE
    # The same bytes as rosbags writes, padding included (rclpy leaves its padding unset).
    assert data == _pose_cdr(frame_id, POSE)
