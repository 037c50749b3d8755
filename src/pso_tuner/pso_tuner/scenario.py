"""Scenarios: a plant, one or more controllers, a reference and a duration, from TOML.

The files speak the units people use: physical angles in degrees (keys ending
``_deg``) and rates in degrees per second (``_deg_s``); they are converted to SI here,
and everything past :func:`load` is SI (model.md "Units"). Controller gains carry no
suffix: they act on the model's own angle unit (``model_units``), whichever it is.

File layout (see ``scenarios/S1.toml`` .. ``S4.toml``)::

    id, title, figure, model_units, duration (s), voltage_limit (V; inf = none)
    [reference]   mode = "step" | "ramp", target_deg, rate_deg_s, initial_deg
    [plant]       any PlantConfig field (angles with _deg)
    [controller]  any ControllerConfig field shared by every candidate
    [[candidates]] key, label, and the fields that differ from [controller]
    [sweep]       parameter, values, label ("... {value:g}"): one candidate per value
    [tuning]      OptimizerSettings fields (method, budget, bounds, ...), plus tune
                  (candidate key), duration, long_duration; ``[pso]``, its older
                  name, is read the same (not both in one file)
    [variants]    lists of model_units, friction, voltage_limit the reproduction runs
    [spread]      the plant's spread: samples, seed, check_samples, check_seed,
                  include_nominal, and one entry per varied parameter (:class:`Spread`)
    [robust]      how a candidate is scored over the variations (:class:`RobustScoring`)
    extends       a packaged scenario name (or path) whose tables this file updates

:func:`load` takes a packaged name (``S1``) or a path to a user's own file.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from adrc_controller.config import SCHEMA as CONTROLLER_SCHEMA
from adrc_controller.config import ControllerConfig
from adrc_controller.reference import reference_at
from theodolite_plant.config import PlantConfig

from . import sim
from .scenario_tables import ScenarioError, check_keys, make, to_si  # noqa: F401
from .settings import OptimizerSettings
from .spread import (  # noqa: F401 (importable from here, as before the split)
    AGGREGATES,
    NORMAL_CLIP_SD,
    SCREENINGS,
    SPREAD_FIELDS,
    RobustScoring,
    Spread,
    SpreadEntry,
    robust_table,
    spread_table,
)

#: Driver limit given to the plant when a variant runs "without a limit" (PlantConfig
#: needs a finite U0); far above any voltage these laws command.
NO_LIMIT_U0 = 1e9
VARIANT_KEYS = ("model_units", "friction", "voltage_limit")
_TOP_KEYS = {
    "id",
    "title",
    "figure",
    "description",
    "model_units",
    "duration",
    "voltage_limit",
    "reference",
    "plant",
    "controller",
    "candidates",
    "sweep",
    "pso",
    "tuning",
    "variants",
    "spread",
    "robust",
    "extends",
}
_PSO_EXTRA = ("tune", "duration", "long_duration")


@dataclass(frozen=True)
class Reference:
    """The commanded angle: a step to ``target`` or a ramp from ``initial`` at ``rate``."""

    mode: str = "step"
    target: float = 0.0  # rad
    rate: float = 0.0  # rad/s, ramp only
    initial: float = 0.0  # rad, the angle the axis starts at (and the ramp from)

    def __post_init__(self):
        if self.mode not in ("step", "ramp"):
            raise ScenarioError(f"reference mode must be step or ramp, got {self.mode!r}")
        if self.mode == "ramp" and not self.rate > 0:
            raise ScenarioError("a ramp reference needs rate_deg_s > 0")

    def series(self, n_samples: int, sample_time: float) -> np.ndarray:
        """Reference (rad) at episode times ``t_k = k*T``, from the controller's own
        :func:`reference_at` so the node and the simulator agree (read-only: one
        array serves every plant a study simulates, and building it costs as much as
        simulating a candidate)."""
        return _series(self, n_samples, sample_time)


@functools.lru_cache(maxsize=32)
def _series(ref: Reference, n_samples: int, sample_time: float) -> np.ndarray:
    out = np.array(
        [
            reference_at(ref.mode, k * sample_time, ref.target, ref.rate, ref.initial)
            for k in range(n_samples)
        ]
    )
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class Candidate:
    key: str
    label: str
    controller: ControllerConfig


@dataclass(frozen=True)
class Scenario:
    """One scenario, SI throughout. ``pso`` is None where no tuning is part of it."""

    id: str
    title: str
    duration: float
    reference: Reference
    plant: PlantConfig
    candidates: tuple[Candidate, ...]
    figure: str = ""
    description: str = ""
    variants: dict = field(default_factory=dict)
    pso: OptimizerSettings | None = None
    pso_tune: str = ""
    pso_duration: float = 0.0
    long_duration: float = 0.0
    source: str = ""
    spread: Spread | None = None
    robust: RobustScoring | None = None

    @property
    def model_units(self) -> str:
        return self.plant.model_units

    @property
    def friction(self) -> str:
        return self.plant.friction

    @property
    def voltage_limit(self) -> float:
        return self.candidates[0].controller.voltage_limit

    @property
    def sample_time(self) -> float:
        return self.plant.sample_time

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(c.label for c in self.candidates)

    def n_samples(self, duration: float | None = None) -> int:
        """Samples in an episode of ``duration`` (s; default the scenario's)."""
        d = self.duration if duration is None else duration
        return int(round(d / self.sample_time))

    def candidate(self, key: str) -> Candidate:
        for c in self.candidates:
            if c.key == key:
                return c
        raise KeyError(f"scenario {self.id} has no candidate {key!r}")

    def replace(self, **changes) -> Scenario:
        return dataclasses.replace(self, **changes)

    def with_candidates(self, *extra: Candidate) -> Scenario:
        return self.replace(candidates=self.candidates + tuple(extra))

    def variant(self, model_units=None, friction=None, voltage_limit=None) -> Scenario:
        """The same scenario in other model units, friction model or voltage limit.

        ``voltage_limit = inf`` removes the limit from both controller and driver.
        Gains keep their numbers (they act on whatever the model unit is).
        """
        plant, cands = self.plant, list(self.candidates)
        if model_units is not None:
            plant = plant.replace(model_units=model_units)
            cands = [
                dataclasses.replace(c, controller=c.controller.replace(model_units=model_units))
                for c in cands
            ]
        if friction is not None:
            plant = plant.replace(friction=friction)
        if voltage_limit is not None:
            v = float(voltage_limit)
            plant = plant.replace(U0=v if math.isfinite(v) else NO_LIMIT_U0)
            cands = [
                dataclasses.replace(c, controller=c.controller.replace(voltage_limit=v))
                for c in cands
            ]
        return self.replace(plant=plant, candidates=tuple(cands))

    def variant_grid(self) -> list[dict]:
        """Every combination of the ``[variants]`` lists, as keyword dicts for variant()."""
        keys = [k for k in VARIANT_KEYS if k in self.variants]
        values = [self.variants[k] for k in keys]
        return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*values)]

    def batch(
        self, duration: float | None = None, candidates=None, input_delay: int = 0
    ) -> sim.Batch:
        """Kernel arrays for the candidates (all by default) over ``duration``
        (``input_delay``: :func:`sim.make_batch`'s)."""
        cands = self.candidates if candidates is None else candidates
        n = self.n_samples(duration)
        ref = self.reference.series(n, self.sample_time)
        controllers = [c.controller for c in cands]
        initial = self.reference.initial
        return sim.make_batch(
            self.plant, controllers, ref, n, initial_angle=initial, input_delay=input_delay
        )

    def simulate(
        self,
        duration: float | None = None,
        record_state: bool = False,
        candidates=None,
        input_delay: int = 0,
    ) -> sim.Traces:
        """Traces of every candidate (or those given) over ``duration`` (s)."""
        cands = self.candidates if candidates is None else candidates
        batch = self.batch(duration, cands, input_delay)
        return sim.run_traces(batch, record_state, labels=[c.label for c in cands])


def _reference(table: dict, source: str) -> Reference:
    where = f"{source} [reference]"
    ref = to_si(table, where)
    check_keys(ref, {"mode", "target", "rate", "initial"}, where)
    return Reference(**ref)


def _plant(table: dict, units: str, limit: float, source: str) -> PlantConfig:
    """The [plant] table in the scenario's units; the driver limit is the scenario's
    voltage_limit unless the table gives U0."""
    values = to_si(table, f"{source} [plant]")
    values["model_units"] = units
    values.setdefault("U0", limit if math.isfinite(limit) else NO_LIMIT_U0)
    return make(PlantConfig, values, f"{source} [plant]")


def _candidates(data: dict, base: dict, source: str) -> tuple[Candidate, ...]:
    """[[candidates]], then one per [sweep] value, else the [controller] table alone."""
    cands = []
    for j, entry in enumerate(data.get("candidates", [])):
        where = f"{source} [[candidates]] #{j + 1}"
        entry = to_si(entry, where)
        key = entry.pop("key", f"c{j + 1}")
        label = entry.pop("label", key)
        cands.append(Candidate(key, label, make(ControllerConfig, {**base, **entry}, where)))
    if "sweep" in data:
        sw = data["sweep"]
        check_keys(sw, {"parameter", "values", "label"}, f"{source} [sweep]")
        name = sw["parameter"]
        fmt = sw.get("label", name + " = {value:g}")
        for value in sw["values"]:
            where = f"{source} [sweep] {name}={value}"
            cfg = make(ControllerConfig, {**base, name: value}, where)
            cands.append(Candidate(f"{name}={value:g}", fmt.format(value=value), cfg))
    if not cands:
        cfg = make(ControllerConfig, base, f"{source} [controller]")
        cands.append(Candidate("base", "controller", cfg))
    keys = [c.key for c in cands]
    if len(set(keys)) != len(keys):
        raise ScenarioError(f"{source}: candidate keys repeat: {keys}")
    return tuple(cands)


def _pso(table: dict | None, cands: tuple[Candidate, ...], source: str):
    """(OptimizerSettings or None, the scenario's own [pso] entries: tune, durations)."""
    if table is None:
        return None, {}
    table = dict(table)
    extra = {k: table.pop(k) for k in _PSO_EXTRA if k in table}
    fields = {f.name for f in dataclasses.fields(OptimizerSettings)}
    check_keys(table, fields, f"{source} [pso]")
    pso = make(OptimizerSettings, table, f"{source} [pso]")
    extra.setdefault("tune", cands[-1].key)
    if extra["tune"] not in [c.key for c in cands]:
        raise ScenarioError(f"{source} [pso]: tune = {extra['tune']!r} is no candidate")
    return pso, extra


def _tuning_as_pso(data: dict, source: str) -> dict:
    """``data`` with its [tuning] table under the older name [pso], which the rest of
    this module reads; a file may give one of them, not both."""
    if "tuning" not in data:
        return data
    if "pso" in data:
        raise ScenarioError(f"{source}: give [tuning] or its older name [pso], not both")
    data = dict(data)
    data["pso"] = data.pop("tuning")
    return data


def _extended(data: dict, source: str, folder: Path | None, seen: tuple = ()) -> dict:
    """``data`` laid over the scenario it ``extends``: its tables update the base's
    tables entry by entry; other values (and lists such as [[candidates]]) replace."""
    name = data["extends"]
    if not isinstance(name, str):
        raise ScenarioError(f"{source}: extends must be a scenario name or path, got {name!r}")
    if name in seen:
        raise ScenarioError(f"{source}: extends goes round in a circle: {[*seen, name]}")
    base, base_source, base_folder = _read(name, folder)
    base = _tuning_as_pso(base, base_source)
    if "extends" in base:
        base = _extended(base, base_source, base_folder, (*seen, name))
    merged = dict(base)
    for key, value in data.items():
        if key == "extends":
            continue
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged


def from_dict(data: dict, source: str = "<dict>", folder: Path | None = None) -> Scenario:
    """Build a scenario from a parsed TOML table (degrees as in the files).

    ``folder``: where a relative ``extends`` path is looked for (the file's folder).
    """
    check_keys(data, _TOP_KEYS, source)
    data = _tuning_as_pso(data, source)
    if "extends" in data:
        data = _extended(data, source, folder)
        check_keys(data, _TOP_KEYS, source)
    for key in ("id", "duration", "reference"):
        if key not in data:
            raise ScenarioError(f"{source}: missing {key!r}")
    # a scenario that names neither runs in the controller's default units and limit
    units = data.get("model_units", CONTROLLER_SCHEMA.specs["model_units"].default)
    limit = float(data.get("voltage_limit", CONTROLLER_SCHEMA.specs["voltage_limit"].default))
    reference = _reference(data["reference"], source)
    plant = _plant(data.get("plant", {}), units, limit, source)
    base = to_si(data.get("controller", {}), f"{source} [controller]")
    base.update(model_units=units, voltage_limit=limit, sample_time=plant.sample_time)
    cands = _candidates(data, base, source)
    pso, extra = _pso(data.get("pso"), cands, source)
    spread = spread_table(data.get("spread"), plant, source)
    robust = robust_table(data.get("robust"), spread, source)
    variants = {k: tuple(v) for k, v in data.get("variants", {}).items()}
    check_keys(variants, VARIANT_KEYS, f"{source} [variants]")
    duration = float(data["duration"])
    if not duration > 0:
        raise ScenarioError(f"{source}: duration must be > 0")
    return Scenario(
        id=str(data["id"]),
        title=data.get("title", str(data["id"])),
        duration=duration,
        reference=reference,
        plant=plant,
        candidates=cands,
        figure=data.get("figure", ""),
        description=data.get("description", ""),
        variants=variants,
        pso=pso,
        pso_tune=extra.get("tune", ""),
        pso_duration=float(extra.get("duration", duration)),
        long_duration=float(extra.get("long_duration", 0.0)),
        source=source,
        spread=spread,
        robust=robust,
    )


def available() -> list[str]:
    """Names of the scenarios shipped with the package."""
    folder = resources.files("pso_tuner") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def _read(name_or_path: str | Path, folder: Path | None = None):
    """(parsed TOML, source name, folder of the file or None) of a packaged name or a
    path; a relative path is looked for in ``folder`` first."""
    path = Path(name_or_path)
    if folder is not None and not path.is_absolute() and (folder / path).exists():
        path = folder / path
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ScenarioError(f"no scenario file {path}")
        text, source, where = path.read_text(encoding="utf-8"), str(path), path.parent
    else:
        names = {n.lower(): n for n in available()}
        name = names.get(str(name_or_path).lower())
        if name is None:
            raise ScenarioError(f"no scenario {name_or_path!r}; packaged: {available()}")
        res = resources.files("pso_tuner") / "scenarios" / f"{name}.toml"
        text, source, where = res.read_text(encoding="utf-8"), f"{name}.toml", None
    try:
        return tomllib.loads(text), source, where
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{source}: {err}") from None


def load(name_or_path: str | Path) -> Scenario:
    """A packaged scenario by name (``"S1"``, case-insensitive) or a TOML file by path."""
    data, source, folder = _read(name_or_path)
    return from_dict(data, source, folder)
