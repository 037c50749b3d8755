"""A one-joint ``sensor_msgs/JointState`` kept serialized: the plant's encoder sample;
and the ``std_msgs/Float64`` of a command, written as and read from its CDR.

rclpy converts a message object to C and serializes it on every publish; a
``Publisher.publish`` of ``bytes`` skips both (measured: 17.8 us a JointState publish
as a message, 4.9 us as bytes, BENCHMARKS.md). The plant's sample has one layout for
a whole episode: one joint name, one frame_id, one value in each of position,
velocity and effort. So rclpy serializes it once (:meth:`JointSample.set_frame`),
the offsets of the numbers are found in that image, and each sample writes only its
stamp and three doubles into it. What goes out deserializes to the message rclpy
would have sent (``test_joint_cdr``): readers see an ordinary JointState.
"""

from __future__ import annotations

import struct

from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

_STAMP = struct.Struct("<iI")  # header.stamp: sec, nanosec, right after the CDR header
_STAMP_AT = 4
_DOUBLE = struct.Struct("<d")
# distinct values that cannot occur elsewhere in the image, to find the doubles by
_MARKS = (1.2345678901234567e-300, 2.3456789012345678e-300, 3.4567890123456789e-300)


class JointSample:
    """The serialized JointState of one joint; :meth:`write` fills in a sample."""

    def __init__(self, joint: str, frame_id: str = ""):
        self._joint = joint
        self.set_frame(frame_id)

    def set_frame(self, frame_id: str):
        """Lay the image out again for ``frame_id`` (the plant's episode number)."""
        msg = JointState(
            name=[self._joint], position=[_MARKS[0]], velocity=[_MARKS[1]], effort=[_MARKS[2]]
        )
        msg.header.frame_id = frame_id
        image = bytearray(serialize_message(msg))
        at = []
        for mark in _MARKS:
            packed = _DOUBLE.pack(mark)
            i = image.find(packed)
            if i < 0 or image.find(packed, i + 1) >= 0:
                raise RuntimeError(f"JointState image without one place for {mark}")
            at.append(i)
        if min(at) < _STAMP_AT + _STAMP.size:
            raise RuntimeError("JointState image of an unexpected layout")
        self._at = tuple(at)
        self._image = image
        self.frame_id = frame_id
        self.write(0, 0.0, 0.0, 0.0)

    def write(self, stamp_ns: int, position: float, velocity: float, effort: float) -> bytes:
        """The image with this sample's stamp and values, ready for ``publish``."""
        image = self._image
        _STAMP.pack_into(image, _STAMP_AT, *divmod(stamp_ns, 1_000_000_000))
        p, v, e = self._at
        _DOUBLE.pack_into(image, p, position)
        _DOUBLE.pack_into(image, v, velocity)
        _DOUBLE.pack_into(image, e, effort)
        self.data = bytes(image)
        return self.data


_HEAD = struct.Struct("<iII")  # stamp sec, nanosec, frame_id length (with its NUL)
_U32 = struct.Struct("<I")


def _pad(offset: int, align: int) -> int:
    """``offset`` moved up to ``align``, counted from the CDR body (after its 4-byte header)."""
    return offset + (-(offset - 4)) % align


class JointReader:
    """Reads the one-joint sample of :class:`JointSample`'s layout straight from its
    CDR: the controller's encoder callback then builds no JointState, Header and Time
    objects (measured: 16 us to deserialize one, 0.3 us to unpack the numbers).
    Anything else, more joints, other names, other lengths, big-endian, damaged,
    gives None, and the caller deserializes it as rclpy would."""

    def __init__(self, joint: str):
        name = joint.encode() + b"\0"
        self._names = _U32.pack(1) + _U32.pack(len(name)) + name  # a sequence of one string

    def read(self, data: bytes) -> tuple[int, str, float, float] | None:
        """``(stamp_ns, frame_id, position, velocity)`` of the joint, or None."""
        n = len(data)
        if n < 16 or data[0] != 0 or data[1] != 1:  # CDR little-endian
            return None
        sec, nanosec, flen = _HEAD.unpack_from(data, 4)
        end = 16 + flen
        if flen == 0 or end > n or data[end - 1] != 0:
            return None
        at = _pad(end, 4)
        names = self._names
        if data[at : at + len(names)] != names:
            return None
        at += len(names)
        values = []
        for _ in range(2):  # position, velocity: one double each
            at = _pad(at, 4)
            if at + 4 > n or _U32.unpack_from(data, at)[0] != 1:
                return None
            at = _pad(at + 4, 8)
            if at + 8 > n:
                return None
            values.append(_DOUBLE.unpack_from(data, at)[0])
            at += 8
        try:
            frame = data[16 : end - 1].decode()
        except UnicodeDecodeError:
            return None
        return sec * 1_000_000_000 + nanosec, frame, values[0], values[1]


_FLOAT64_LE = b"\x00\x01"  # CDR little-endian, no options: what every rmw here sends


_FLOAT64 = struct.Struct("<4sd")
_FLOAT64_HEAD = _FLOAT64_LE + b"\x00\x00"


def float64_cdr(value: float) -> bytes:
    """``std_msgs/Float64(data=value)`` serialized as rclpy would, for a ``publish`` of
    bytes (the controller's command): no message object converted to C per sample."""
    return _FLOAT64.pack(_FLOAT64_HEAD, value)


def read_float64(data: bytes) -> float | None:
    """The value of a serialized ``std_msgs/Float64`` (the plant's command), or None
    for any other layout (big-endian, damaged), which the caller deserializes as rclpy
    would. Measured: 0.5 us a take and read raw, 9.9 us a take as a message."""
    if len(data) == 12 and data[:2] == _FLOAT64_LE:
        return _DOUBLE.unpack_from(data, 4)[0]
    return None
