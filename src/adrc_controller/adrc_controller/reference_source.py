"""Where the controller node's reference comes from, per ``reference_mode``: the
``reference`` topic, or a profile on the episode's sample clock (step, ramp, or the
identification experiment). Part of the controller node (docs/graph.md).

The topic is read when a sample is answered, the newest only (depth 1): a flood of
references costs the loop one take per sample, not an executor wake per message; and it
is only subscribed in reference_mode topic, so that in the other modes a flood on it
costs the process nothing at all (DDS would still receive every message). ``topic``
holds the episode's start angle until a reference has arrived. An angle beyond
``ANGLE_LIMIT`` is ignored (the previous one kept) with a throttled warning.
"""

from __future__ import annotations

import numpy as np
from std_msgs.msg import Float64

from theodolite_common import qos
from theodolite_common.intake import Intake
from theodolite_common.units import ANGLE_LIMIT
from theodolite_common.watch import Throttle

from .reference import identification_profile, reference_at


class ReferenceSource:
    """The reference of a node's samples; ``bad`` counts the ignored messages."""

    def __init__(self, node):
        self._node = node
        self.intake: Intake | None = None
        self._topic_value: float | None = None
        self._profile: np.ndarray | None = None  # identify mode, built when first used
        self._profile_key: tuple[float, float] | None = None
        self.bad = Throttle()

    def follow(self, cfg) -> None:
        """Subscribe the topic in reference_mode topic, and only then."""
        topic = cfg.reference_mode == "topic"
        if topic and self.intake is None:
            self.intake = Intake(self._node, Float64, "reference", qos.LATCHED)
        elif not topic and self.intake is not None:
            self.intake.destroy()
            self.intake = None

    def at(self, cfg, k: int, t: float, start: float) -> float:
        """The reference (rad) of sample ``k`` (episode time ``t``) of an episode that
        began at the angle ``start``."""
        if cfg.reference_mode == "topic":
            for msg, _info in self.intake.take(1):
                self.offer(msg.data)
            return start if self._topic_value is None else self._topic_value
        if cfg.reference_mode == "identify":
            p = self._identification(cfg)
            return start + float(p[min(max(k, 0), len(p) - 1)])
        return reference_at(cfg.reference_mode, t, cfg.reference_target, cfg.reference_rate, start)

    def offer(self, ref: float) -> None:
        """A reference from the topic: kept if usable."""
        if -ANGLE_LIMIT <= ref <= ANGLE_LIMIT:  # (NaN compares false)
            self._topic_value = ref
        elif self.bad():
            self._node.get_logger().warning(
                f"ignored reference {ref} rad (usable: finite, |ref| <= {ANGLE_LIMIT:g} rad); "
                f"{self.bad.count} ignored so far"
            )

    def _identification(self, cfg) -> np.ndarray:
        """The experiment's samples for the current period and scale (built once each)."""
        key = (cfg.sample_time, cfg.reference_scale)
        if self._profile is None or self._profile_key != key:
            self._profile = identification_profile(*key)
            self._profile_key = key
        return self._profile

    def destroy(self) -> None:
        if self.intake is not None:
            self.intake.destroy()
            self.intake = None
