"""The diagnostic streams' layout: rows of named float64 fields, several samples a message.

``plant_truth`` and ``controller_state`` carry one row per sample. A message per
sample made them most of the graph's messages, and each message costs its publisher,
DDS and every reader a fixed price however small it is (BENCHMARKS.md), so a node
sends ``BATCH`` rows in one ``std_msgs/Float64MultiArray``:

* ``layout.dim[0]``: label ``"sample"``, size = rows in this message, stride = rows * fields;
* ``layout.dim[1]``: label = the field names joined by ``","``, size = stride = fields;
* ``data``: the rows one after the other (row-major).

A message with a single dimension (label = the field names, as bags recorded before
batching hold) is one row. :func:`rows` reads both.
"""

from __future__ import annotations

import array
from collections.abc import Callable, Sequence

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

#: rows per message by default: 10 ms of samples at 1 kHz
BATCH = 10


def batch_spec(topic: str):
    """The read-only ``diagnostic_batch`` parameter of a node that publishes ``topic``."""
    from .schema import ParamSpec

    return ParamSpec(
        "diagnostic_batch",
        BATCH,
        f"{topic} rows per message (theodolite_common.diagnostics); 1 sends a message per "
        "sample, more cost the graph less CPU per sample",
        "",
        lo=1,
        hi=1000,
        integer=True,
        read_only=True,
    )


def rows(msg) -> tuple[tuple[str, ...], np.ndarray]:
    """Field names and the rows (2-D float64 array, one row per sample) of ``msg``,
    batched or single-row; unlabelled data is named f0, f1, ..."""
    dims = msg.layout.dim
    data = np.asarray(msg.data, dtype=np.float64)
    label = dims[-1].label if dims else ""
    names = tuple(label.split(",")) if label else ()
    width = len(names) or len(data)
    if width == 0 or len(data) % width:
        names, width = tuple(f"f{i}" for i in range(len(data))), max(len(data), 1)
    if not names:
        names = tuple(f"f{i}" for i in range(width))
    return names, data.reshape(-1, width)


class RowBatcher:
    """Collects rows and publishes them ``batch`` at a time through ``publish``.

    Fill :meth:`next_row` (a float64 view into the message buffer), then
    :meth:`commit` it; the message goes out when it is full, or by :meth:`flush`
    (episode ends, idle periods, shutdown), which sends only the rows committed.
    """

    def __init__(self, fields: Sequence[str], publish: Callable, batch: int = BATCH):
        if batch < 1:
            raise ValueError(f"batch must be >= 1, not {batch}")
        self.fields = tuple(fields)
        self.batch = batch
        self._publish = publish
        self._width = len(self.fields)
        self._label = ",".join(self.fields)
        self._msg = self._message(batch)
        self._rows = np.frombuffer(self._msg.data, dtype=np.float64).reshape(batch, self._width)
        self._views = list(self._rows)
        self.waiting = 0  # rows committed, not yet published

    def _message(self, n: int) -> Float64MultiArray:
        msg = Float64MultiArray()
        msg.layout.dim = [
            MultiArrayDimension(label="sample", size=n, stride=n * self._width),
            MultiArrayDimension(label=self._label, size=self._width, stride=self._width),
        ]
        msg.data = array.array("d", bytes(8 * n * self._width))
        return msg

    def next_row(self) -> np.ndarray:
        """The row to fill for the next sample (written in place, sent on commit)."""
        return self._views[self.waiting]

    def commit(self) -> None:
        """The row from :meth:`next_row` is complete; publish if the batch is full."""
        self.waiting += 1
        if self.waiting == self.batch:
            self.waiting = 0
            self._publish(self._msg)

    def flush(self) -> None:
        """Publish the rows committed so far (nothing if none)."""
        n, self.waiting = self.waiting, 0
        if n == 0:
            return
        part = self._message(n)
        part.data = array.array("d", self._rows[:n].tobytes())
        self._publish(part)
