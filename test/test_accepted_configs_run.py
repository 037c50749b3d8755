"""Whatever the configuration libraries accept, the loop can run (hypothesis): the nodes
accept what ``ControllerConfig`` and ``PlantConfig`` accept (test_reliability_params
checks that on the live nodes), and a set accepted that the loop cannot run (configure,
step) kills the node at its next tick with the set already in force.

No ROS here: apart from the live nodes of test_reliability_params, these run in the
quick set (pytest --quick).
"""

from __future__ import annotations

import signal
from contextlib import contextmanager

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from adrc_controller import config as controller_config
from adrc_controller.config import ControllerConfig
from theodolite_common.schema import ParameterError, ParamSpec, Schema
from theodolite_plant import config as plant_config
from theodolite_plant.config import PlantConfig

# shrinking a set that runs out of CPU_LIMIT takes CPU_LIMIT per attempt
pytestmark = pytest.mark.timeout(600)

#: s of CPU for one set's validation (milliseconds): a set the library needs longer for
#: holds the node's parameter service that long, or for ever; it fails here instead of
#: hanging the run (the ticks are left out: numba compiles on the first of each kind)
CPU_LIMIT = 5.0

HYPOTHESIS = settings(
    max_examples=300,
    deadline=None,
    database=None,  # no .hypothesis folder in the workspace
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


# --- the libraries alone: what a schema accepts, the loop can run ---------------------------


@contextmanager
def cpu_limit(values: dict):
    """TimeoutError once this process has spent CPU_LIMIT s of CPU in the block (a CPU
    timer: pytest-timeout holds SIGALRM, and a loaded machine stretches wall time)."""

    def expire(signum, frame):
        raise TimeoutError(f"over {CPU_LIMIT:g} s of CPU for {values}")

    old = signal.signal(signal.SIGVTALRM, expire)
    signal.setitimer(signal.ITIMER_VIRTUAL, CPU_LIMIT)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_VIRTUAL, 0)
        signal.signal(signal.SIGVTALRM, old)


def _valid_values(spec: ParamSpec):
    if spec.choices is not None:
        return st.sampled_from(spec.choices)
    if spec.kind is bool:
        return st.booleans()
    if spec.kind is int:
        return st.integers(int(spec.lo), min(int(spec.hi), int(spec.lo) + 50))
    lo = spec.lo if spec.lo is not None else -1e300
    hi = spec.hi if spec.hi is not None else 1e300
    extremes = [v for v in (5e-324, 1e-300, 1e-200, 1e200, 1e300) if lo <= v <= hi]
    return st.one_of(st.floats(lo, hi), st.sampled_from(extremes or [float(spec.default)]))


def _valid_sets(schema: Schema):
    optional = {s.name: _valid_values(s) for s in schema if not s.read_only}
    return st.fixed_dictionaries({}, optional=optional)


@HYPOTHESIS
@given(values=_valid_sets(controller_config.SCHEMA))
@example(values={"r": 5e-324})
@example(values={"h0": 1e-200})
@example(values={"omega_c": 1e200})
@example(values={"eso": "linear", "omega_o": 1e200})
@example(values={"excitation": "multisine", "excitation_low": 1e-300})  # high/low is inf
@example(values={"excitation": "multisine", "excitation_high": 2.01, "excitation_lines": 2000})
def test_every_controller_config_the_library_accepts_runs(values):
    """What ControllerConfig accepts (and so the node accepts), the node's tick must be
    able to run: configure, reset, step. Anything raised there kills the node; a set
    that takes the library seconds to judge holds the node's parameter service as
    long."""
    from adrc_controller.controller import Controller

    try:
        with cpu_limit(values):
            config = ControllerConfig.from_values(values)
    except ParameterError:
        return
    ctl = Controller(config)
    ctl.reset(0.1)
    for y, ref in ((0.1, 0.2), (0.12, 0.2), (0.0, -1.0), (1e3, 0.0)):
        ctl.update(y, ref)


@HYPOTHESIS
@given(values=_valid_sets(plant_config.SCHEMA))
@example(values={"ra": 5e-324})
@example(values={"ra": 1e-300, "J": 1e-300})
def test_every_plant_config_the_library_accepts_runs(values):
    """What PlantConfig accepts, the plant node's loop must be able to run:
    reconfigure, step, measure, truth."""
    import numpy as np

    from theodolite_plant.model import TRUTH_FIELDS, Plant

    try:
        with cpu_limit(values):
            config = PlantConfig.from_values(values)
    except ParameterError:
        return
    plant = Plant(PlantConfig())
    plant.reconfigure(config)  # what the node does with an accepted set
    out = np.empty(len(TRUTH_FIELDS))
    for u in (9.0, -9.0, 0.0, 3.0):
        plant.step_one(u)
        plant.measure_one()
        plant.truth_into(out)
