"""Batched diagnostic rows: what a node sends is what every reader gets back, row by row,
in the batched layout and in the single-row layout of older bags."""

from __future__ import annotations

import array

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from theodolite_common.diagnostics import RowBatcher, rows

FIELDS = ("t", "theta", "stamp")


def _batcher(batch):
    sent = []
    return RowBatcher(FIELDS, lambda m: sent.append(serialize_message(m)), batch), sent


def _fill(b, values):
    for v in values:
        row = b.next_row()
        row[:] = v
        b.commit()


def test_full_batches_and_a_flushed_part_come_back_row_for_row_through_cdr():
    b, sent = _batcher(4)
    want = np.arange(30, dtype=float).reshape(10, 3) + 0.5
    _fill(b, want)
    assert len(sent) == 2 and b.waiting == 2  # 4 + 4 sent, 2 waiting
    b.flush()
    b.flush()  # nothing left: sends nothing
    assert len(sent) == 3
    got = [rows(deserialize_message(d, Float64MultiArray)) for d in sent]
    assert all(names == FIELDS for names, _ in got)
    assert [len(t) for _, t in got] == [4, 4, 2]
    np.testing.assert_array_equal(np.vstack([t for _, t in got]), want)
    layout = deserialize_message(sent[2], Float64MultiArray).layout.dim
    assert (layout[0].label, layout[0].size, layout[0].stride) == ("sample", 2, 6)
    assert (layout[1].label, layout[1].size, layout[1].stride) == ("t,theta,stamp", 3, 3)


def test_the_buffer_of_a_sent_batch_is_reused_without_touching_what_was_sent():
    b, sent = _batcher(2)
    _fill(b, [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    b.flush()
    first = rows(deserialize_message(sent[0], Float64MultiArray))[1]
    np.testing.assert_array_equal(first, [[1, 2, 3], [4, 5, 6]])


def test_a_single_row_message_of_an_older_bag_is_one_row():
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=",".join(FIELDS), size=3, stride=3)]
    msg.data = array.array("d", [1.0, 2.0, 3.0])
    names, table = rows(msg)
    assert names == FIELDS and table.shape == (1, 3)


def test_unlabelled_or_ragged_data_gets_positional_names():
    msg = Float64MultiArray(data=[1.0, 2.0, 3.0, 4.0])
    assert rows(msg)[0] == ("f0", "f1", "f2", "f3")
    msg.layout.dim = [MultiArrayDimension(label="a,b,c", size=3, stride=3)]  # 4 values
    names, table = rows(msg)
    assert names == ("f0", "f1", "f2", "f3") and table.shape == (1, 4)


def test_a_batch_below_one_row_is_refused():
    with pytest.raises(ValueError, match="batch"):
        RowBatcher(FIELDS, lambda m: None, 0)
