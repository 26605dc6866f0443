"""The command's wire format (umanip_ros.core.data.cdr): the bytes rosbags writes, both ways."""

import math
import struct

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
