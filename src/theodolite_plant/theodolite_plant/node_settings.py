"""The plant node's own settings: how it runs the model, not the model (that is
:mod:`.config`). One schema declares them as ROS parameters and validates them;
:func:`build` splits a full parameter set into the model's config and these."""

from __future__ import annotations

from dataclasses import dataclass

from theodolite_common.diagnostics import batch_spec
from theodolite_common.scheduling import priority_spec
from theodolite_common.schema import ParamSpec, Schema
from theodolite_common.units import ANGLE_LIMIT

from .config import SCHEMA, PlantConfig

CLOCK_MODES = ("realtime", "lockstep")

NODE_SCHEMA = Schema(
    [
        ParamSpec(
            "clock_mode",
            "realtime",
            "realtime: 1 kHz on the node clock, deadline-scheduled; lockstep: the plant "
            "publishes /clock and advances one sample per motor_voltage command",
            "",
            choices=CLOCK_MODES,
            read_only=True,
        ),
        ParamSpec(
            "command_timeout",
            0.05,
            "realtime: with no valid motor_voltage command for this long the driver "
            "applies 0 V until the next one",
            "s",
            # from two periods (one late command is no outage) to what a servo may run
            # unwatched at full voltage; a bigger value would switch the watchdog off
            lo=0.002,
            hi=2.0,
        ),
        ParamSpec(
            "initial_angle",
            0.0,
            "angle the plant starts at, and returns to at rest on ~/reset",
            "rad",
            lo=-ANGLE_LIMIT,
            hi=ANGLE_LIMIT,
        ),
        ParamSpec("publish_truth", True, "publish plant_truth every sample", ""),
        batch_spec("plant_truth"),
        ParamSpec(
            "clock_period",
            0.01,
            "lockstep: /clock is published for the samples whose episode time is a "
            "multiple of this, for an episode's last sample and with every resend; the "
            "loop nodes take time from the samples' stamps, so /clock need not wake "
            "every node at every sample",
            "s",
            lo=0.0,
            hi=1.0,
        ),
        ParamSpec(
            "episode_samples",
            0,
            "lockstep: after this many samples of an episode the plant holds (time stops, "
            "nothing is published) until the next ~/reset; 0 runs on",
            "",
            lo=0,
            hi=10**9,
            integer=True,
        ),
        priority_spec(),
    ]
)
FULL_SCHEMA = Schema([*SCHEMA, *NODE_SCHEMA])


@dataclass(frozen=True)
class NodeSettings:
    clock_mode: str
    command_timeout: float
    initial_angle: float
    publish_truth: bool
    clock_period: float
    episode_samples: int
    diagnostic_batch: int
    thread_priority: int


def build(values: dict) -> tuple[PlantConfig, NodeSettings]:
    """The plant config and node settings of a full, schema-checked parameter set."""
    plant = {k: v for k, v in values.items() if k in SCHEMA}
    node = {k: v for k, v in values.items() if k in NODE_SCHEMA}
    return PlantConfig.from_values(plant), NodeSettings(**node)
