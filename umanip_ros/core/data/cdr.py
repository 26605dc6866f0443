"""The relay's wire formats: a ``geometry_msgs/msg/Twist`` and a ``PoseStamped`` as CDR bytes.

A Twist is six float64 (``linear.x y z``, ``angular.x y z``) after the 4-byte CDR encapsulation
header, with no padding (each double falls on an 8-byte boundary of the body).  The relay reads
every space-mouse input and sends and records every command in this form, at 1 kHz: packing the
six numbers costs a small part of what a message object and rclpy's or rosbags' serializer
cost.  The bytes are exactly what rclpy and rosbags produce for the same message (tested).

A PoseStamped is the header (``stamp.sec`` int32, ``stamp.nanosec`` uint32, ``frame_id`` as a
uint32 length with the closing NUL, then its bytes) and seven float64 (``position``,
``orientation``) from the next 8-byte boundary of the body (4-byte in XCDR2).  The relay reads
the frame and the seven numbers of every pose from the bytes and records the bytes as received,
and the demo's watcher its stamp too (:func:`stamp_ns_from_cdr`).
"""

import math
import struct

import numpy as np

from umanip_ros.core.errors import DataError

#: Encapsulation headers: CDR (XCDR1) little endian and big endian, no options.
CDR_LE = b'\x00\x01\x00\x00'
CDR_BE = b'\x00\x00\x00\x00'
#: Plain XCDR2, which aligns doubles to 4 bytes only: for a Twist the same layout.
CDR2_LE = b'\x00\x07\x00\x00'
CDR2_BE = b'\x00\x06\x00\x00'
_LITTLE, _BIG = struct.Struct('<6d'), struct.Struct('>6d')
#: Per encapsulation: the byte order and the alignment of a double in the body.
_LAYOUT = {CDR_LE: ('<', 8), CDR_BE: ('>', 8), CDR2_LE: ('<', 4), CDR2_BE: ('>', 4)}
_POSE = {order: (struct.Struct(order + 'I'), struct.Struct(order + '7d')) for order in '<>'}
_TWIST = {CDR_LE: _LITTLE, CDR2_LE: _LITTLE, CDR_BE: _BIG, CDR2_BE: _BIG}
_STAMP = {order: struct.Struct(order + 'iI') for order in '<>'}
_U32 = {order: struct.Struct(order + 'I') for order in '<>'}
#: Bytes of a Twist: the header and the six doubles.
TWIST_CDR_SIZE = len(CDR_LE) + _TWIST[CDR_LE].size


def finite_floats(values, size, what):
    """``values`` as a list of ``size`` finite floats; raises :class:`DataError` naming ``what``
    otherwise.  A list or tuple is read without numpy: the relay's path, where building an
    array costs more than the numbers' own arithmetic."""
    if isinstance(values, (list, tuple)) and len(values) == size:
        try:
            v = [float(x) for x in values]
        except (TypeError, ValueError):
            v = None
        if v is not None and all(map(math.isfinite, v)):
            return v
    try:
        v = np.asarray(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):     # not numbers at all, or ragged
        v = None
    if v is None or v.shape != (size,) or not np.isfinite(v).all():
        got = values if v is None else v.tolist()
        raise DataError(f'{what}: expected {size} finite numbers, got {got!r}')
    return v.tolist()


def twist_to_cdr(twist6):
    """The CDR bytes (little endian, as rclpy on x86 writes them) of a twist ``vx .. wz``."""
    return CDR_LE + _TWIST[CDR_LE].pack(*twist6)


def twist_from_cdr(data):
    """The six numbers ``vx .. wz`` of a Twist's CDR bytes, as a tuple of floats.

    Raises
    ------
    DataError
        ``data`` is not a plain CDR Twist (another encapsulation, such as a parameter list,
        or the wrong length); the general deserializer reads those.
    """
    packer = _TWIST.get(bytes(data[:4]))
    # A writer may pad the end to a multiple of 4 or 8 bytes.
    if packer is None or not TWIST_CDR_SIZE <= len(data) <= TWIST_CDR_SIZE + 4:
        raise DataError(f'not a plain CDR Twist: {len(data)} bytes with encapsulation '
                        f'{bytes(data[:4]).hex()}')
    return packer.unpack_from(data, len(CDR_LE))


def stamp_ns_from_cdr(data):
    """The header stamp (ns) of a message that begins with a ``std_msgs/Header`` (a
    PoseStamped, a JointState), from its CDR bytes: ``stamp.sec`` int32 and ``stamp.nanosec``
    uint32 first in the body, in every encapsulation here.

    Raises
    ------
    DataError
        Another encapsulation, or too short; the general deserializer reads those.
    """
    layout = _LAYOUT.get(bytes(data[:4]))
    if layout is None or len(data) < len(CDR_LE) + 8:
        raise DataError(f'not a plain CDR message with a header: {len(data)} bytes with '
                        f'encapsulation {bytes(data[:4]).hex()}')
    sec, nanosec = _STAMP[layout[0]].unpack_from(data, len(CDR_LE))
    return sec * 1_000_000_000 + nanosec


def pose_stamped_from_cdr(data):
    """``(frame_id, (x, y, z, qx, qy, qz, qw))`` of a PoseStamped's CDR bytes.

    Raises
    ------
    DataError
        ``data`` is not a plain CDR PoseStamped (another encapsulation, too short, a frame id
        that is not NUL-terminated UTF-8); the general deserializer reads those.
    """
    data = memoryview(data)
    layout = _LAYOUT.get(bytes(data[:4]))
    if layout is None or len(data) < 16:
        raise DataError(f'not a plain CDR PoseStamped: {len(data)} bytes with encapsulation '
                        f'{bytes(data[:4]).hex()}')
    order, align = layout
    length_of, pose_of = _POSE[order]
    body = len(CDR_LE)
    (length,) = length_of.unpack_from(data, body + 8)
    end = body + 12 + length
    start = body + -(-(12 + length) // align) * align
    if length < 1 or len(data) < start + pose_of.size or data[end - 1] != 0:
        raise DataError(f'not a plain CDR PoseStamped: frame id of {length} bytes in a '
                        f'message of {len(data)}')
    try:
        frame_id = bytes(data[body + 12:end - 1]).decode()
    except UnicodeDecodeError as err:
        raise DataError(f'not a plain CDR PoseStamped: frame id {err}') from None
    return frame_id, pose_of.unpack_from(data, start)


def joint_state_from_cdr(data):
    """``(stamp_ns, names, positions)`` of a ``sensor_msgs/JointState``'s CDR bytes (XCDR1).

    After the header come ``name`` (a uint32 count, then each string as its uint32 length with
    the closing NUL and its bytes, each length on a 4-byte boundary), then ``position`` (a
    uint32 count, the doubles from the next 8-byte boundary of the body); ``velocity`` and
    ``effort`` follow, unread.

    Raises
    ------
    DataError
        Not XCDR1 (XCDR2 frames a sequence of strings differently), or bytes that end early or
        hold a name that is not NUL-terminated UTF-8; the general deserializer reads those.
    """
    data = memoryview(data)
    header = bytes(data[:4])
    if header not in (CDR_LE, CDR_BE):
        raise DataError(f'not a plain XCDR1 JointState: encapsulation {header.hex()}')
    order = '<' if header == CDR_LE else '>'
    u32, body = _U32[order], len(CDR_LE)
    try:
        sec, nanosec = _STAMP[order].unpack_from(data, body)
        offset = _aligned(8 + 4 + u32.unpack_from(data, body + 8)[0], 4)  # past the frame id
        (n_names,) = u32.unpack_from(data, body + offset)
        offset += 4
        names = []
        for k in range(n_names):
            offset = _aligned(offset, 4)
            (length,) = u32.unpack_from(data, body + offset)
            end = body + offset + 4 + length
            if length < 1 or end > len(data) or data[end - 1] != 0:
                raise DataError(f'not a plain XCDR1 JointState: name {k} of {length} bytes')
            names.append(bytes(data[body + offset + 4:end - 1]).decode())
            offset += 4 + length
        offset = _aligned(offset, 4)
        (count,) = u32.unpack_from(data, body + offset)
        positions = struct.unpack_from(f'{order}{count}d', data,
                                       body + _aligned(offset + 4, 8))
    except (struct.error, UnicodeDecodeError) as err:
        raise DataError(f'not a plain XCDR1 JointState: {err}') from None
    return sec * 1_000_000_000 + nanosec, names, positions


def pose_stamped_to_cdr(stamp_ns, frame_id, pose7):
    """The CDR bytes (little endian, as rclpy on x86 writes them) of a PoseStamped."""
    frame = frame_id.encode() + b'\0'
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    head = _STAMP['<'].pack(sec, nanosec) + _U32['<'].pack(len(frame)) + frame
    return CDR_LE + head + b'\0' * (-len(head) % 8) + _POSE['<'][1].pack(*pose7)


def _aligned(offset, size):
    return -(-offset // size) * size
