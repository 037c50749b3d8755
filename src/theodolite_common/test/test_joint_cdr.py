"""The plant's pre-serialized encoder sample is the JointState rclpy would send."""

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from theodolite_common.joint_cdr import JointReader, JointSample


@pytest.mark.parametrize("frame_id", ["", "0", "7", "12", "123", "1234", "1234567890123"])
def test_a_written_sample_deserializes_to_its_values(frame_id):
    rng = np.random.default_rng(len(frame_id))
    sample = JointSample("vertical_axis", frame_id)
    for _ in range(50):
        stamp = int(rng.integers(0, 2**31 * 10**9))
        p, v, e = rng.normal(size=3) * 10.0 ** rng.integers(-300, 300, size=3)
        msg = deserialize_message(sample.write(stamp, p, v, e), JointState)
        assert msg.header.frame_id == frame_id
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
        assert list(msg.name) == ["vertical_axis"]
        assert list(msg.position) == [p] and list(msg.velocity) == [v]
        assert list(msg.effort) == [e]


def test_the_image_is_as_long_as_rclpy_s_and_takes_a_new_frame():
    sample = JointSample("vertical_axis", "3")
    ref = JointState(name=["vertical_axis"], position=[1.0], velocity=[2.0], effort=[3.0])
    ref.header.frame_id = "3"
    assert len(sample.data) == len(serialize_message(ref))
    sample.set_frame("10000")
    out = deserialize_message(sample.write(5, math.inf, -0.0, math.nan), JointState)
    assert out.header.frame_id == "10000"
    assert out.position[0] == math.inf and math.copysign(1, out.velocity[0]) < 0
    assert math.isnan(out.effort[0])


def _cdr(frame_id="4", names=("vertical_axis",), position=(0.5,), velocity=(-2.0,), effort=()):
    msg = JointState(
        name=list(names), position=list(position), velocity=list(velocity), effort=list(effort)
    )
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    return serialize_message(msg)


@pytest.mark.parametrize("frame_id", ["", "0", "12", "123", "1234", "99999"])
@pytest.mark.parametrize("effort", [(), (1.5,), (1.0, 2.0)])
def test_the_reader_reads_the_one_joint_layout_whatever_the_frame_and_effort(frame_id, effort):
    reader = JointReader("vertical_axis")
    assert reader.read(_cdr(frame_id, effort=effort)) == (12_000_000_345, frame_id, 0.5, -2.0)
    data = JointSample("vertical_axis", frame_id).write(7, 1.25, 3.5, 9.0)
    assert reader.read(data) == (7, frame_id, 1.25, 3.5)


@pytest.mark.parametrize(
    "data",
    [
        _cdr(names=("azimuth",)),
        _cdr(names=("vertical_axis", "azimuth"), position=(1.0, 2.0), velocity=(3.0, 4.0)),
        _cdr(names=()),
        _cdr(position=()),
        _cdr(velocity=()),
        _cdr(position=(1.0, 2.0)),
        _cdr()[:30],
        _cdr()[:-9],
        b"",
        b"\x00\x00" + _cdr()[2:],  # big-endian CDR
    ],
    ids=[
        "other name",
        "two joints",
        "no names",
        "no position",
        "no velocity",
        "two positions",
        "cut in the name",
        "cut in a value",
        "empty",
        "big-endian",
    ],
)
def test_the_reader_leaves_every_other_message_to_the_deserializer(data):
    assert JointReader("vertical_axis").read(data) is None


def test_a_command_reads_as_rclpy_serializes_it():
    from std_msgs.msg import Float64

    from theodolite_common.joint_cdr import read_float64

    rng = np.random.default_rng(3)
    values = [0.0, -0.0, 9.0, -9.0, math.inf, -math.inf, *rng.normal(size=50) * 1e3]
    for u in values:
        assert read_float64(serialize_message(Float64(data=u))) == u
    assert math.isnan(read_float64(serialize_message(Float64(data=math.nan))))


def test_a_command_written_raw_is_what_rclpy_serializes():
    from std_msgs.msg import Float64

    from theodolite_common.joint_cdr import float64_cdr

    rng = np.random.default_rng(5)
    for u in [0.0, -0.0, 9.0, -9.0, math.inf, math.nan, 5e-324, *rng.normal(size=50) * 1e3]:
        data = float64_cdr(u)
        assert data == serialize_message(Float64(data=u))
        back = deserialize_message(data, Float64).data
        assert back == u or (math.isnan(u) and math.isnan(back))


def test_a_command_in_another_layout_is_left_to_the_deserializer():
    import struct

    from std_msgs.msg import Float64

    from theodolite_common.joint_cdr import read_float64

    big_endian = b"\x00\x00\x00\x00" + struct.pack(">d", 2.5)
    assert read_float64(big_endian) is None
    assert deserialize_message(big_endian, Float64).data == 2.5  # rclpy reads it
    good = serialize_message(Float64(data=1.0))
    for other in (good[:-1], good + b"\x00", b"", good[:4]):
        assert read_float64(other) is None
