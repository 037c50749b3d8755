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
    [pso]         PSOSettings fields, plus tune (candidate key), duration, long_duration
    [variants]    lists of model_units, friction, voltage_limit the reproduction runs
    [spread]      the plant's spread: samples, seed, check_samples, check_seed,
                  include_nominal, and one entry per varied parameter (:class:`Spread`)
    [robust]      how a candidate is scored over the variations (:class:`RobustScoring`)
    extends       a packaged scenario name (or path) whose tables this file updates

:func:`load` takes a packaged name (``S1``) or a path to a user's own file.
"""

from __future__ import annotations

import dataclasses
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
from theodolite_plant.config import SCHEMA as PLANT_SCHEMA
from theodolite_plant.config import PlantConfig

from . import sim
from .pso import PSOSettings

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
    "variants",
    "spread",
    "robust",
    "extends",
}
_PSO_EXTRA = ("tune", "duration", "long_duration")


class ScenarioError(ValueError):
    """A scenario file is malformed; the message names the file and the entry."""


def to_si(table: dict, where: str = "") -> dict:
    """Copy of ``table`` with ``name_deg`` -> ``name`` in rad, ``name_deg_s`` -> rad/s."""
    out = {}
    for key, value in table.items():
        for suffix in ("_deg_s", "_deg"):
            if key.endswith(suffix):
                name = key[: -len(suffix)]
                if name in out or name in table:
                    raise ScenarioError(f"{where}: both {key} and {name} given")
                out[name] = math.radians(value)
                break
        else:
            out[key] = value
    return out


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
        :func:`reference_at` so the node and the simulator agree."""
        return np.array(
            [
                reference_at(self.mode, k * sample_time, self.target, self.rate, self.initial)
                for k in range(n_samples)
            ]
        )


#: Plant fields a spread may vary: every real-valued one but the driver limit U0, which
#: is the scenario's voltage_limit (varying it would change the problem, not the plant).
SPREAD_FIELDS = tuple(s.name for s in PLANT_SCHEMA if s.kind is float and s.name != "U0")
_SPREAD_CONTROL = ("samples", "seed", "check_samples", "check_seed", "include_nominal")
_ENTRY_KEYS = ("dist", "relative", "low", "high", "mean", "sd", "fields")
#: A normal draw is clipped to mean +- this many standard deviations, so that every
#: spread has a finite range that can be checked when the file loads.
NORMAL_CLIP_SD = 3.0


@dataclass(frozen=True)
class SpreadEntry:
    """One varied quantity: a number drawn per variation, SI.

    ``relative``: the draw is a factor on each field's nominal value (a group of
    ``fields`` shares it: fc and fs scaled together keep fs >= fc); otherwise it is the
    field's value itself. ``uniform`` draws from [low, high]; ``normal`` from
    N(mean, sd) clipped to [low, high] (mean None: the plant's nominal value).
    """

    name: str
    fields: tuple[str, ...]
    dist: str
    relative: bool
    low: float
    high: float
    mean: float | None = None
    sd: float = 0.0

    def draw(self, rng: np.random.Generator, nominal: float) -> float:
        """One draw (a factor if relative, else a value) from ``rng``."""
        if self.dist == "uniform":
            return float(rng.uniform(self.low, self.high))
        center = self.mean if self.mean is not None else (1.0 if self.relative else nominal)
        return float(np.clip(rng.normal(center, self.sd), *self.bounds(nominal)))

    def bounds(self, nominal: float) -> tuple[float, float]:
        """The draw's range (factor or value) around ``nominal``."""
        if self.dist == "uniform":
            return self.low, self.high
        center = self.mean if self.mean is not None else (1.0 if self.relative else nominal)
        lo = max(center - NORMAL_CLIP_SD * self.sd, self.low)
        return lo, min(center + NORMAL_CLIP_SD * self.sd, self.high)

    def value_range(self, field_name: str, plant: PlantConfig) -> tuple[float, float]:
        """Smallest and largest value of ``field_name`` this entry can give ``plant``."""
        nominal = getattr(plant, field_name)
        lo, hi = self.bounds(nominal)
        if not self.relative:
            return lo, hi
        return tuple(sorted((nominal * lo, nominal * hi)))


@dataclass(frozen=True)
class Spread:
    """A plant's spread: ``samples`` variations drawn from ``entries`` with ``seed``.

    Variation ``v`` has a generator of its own (``SeedSequence(seed, spawn_key=(v,))``)
    that draws the entries in name order, then the variation's encoder noise seed: the
    first 16 of 64 variations are the 16 variations, whatever the count. With
    ``include_nominal`` variation 0 is the nominal plant. ``check_samples`` and
    ``check_seed`` give the fresh set tuned gains are checked on.
    """

    entries: tuple[SpreadEntry, ...]
    samples: int = 16
    seed: int = 0
    check_samples: int = 64
    check_seed: int = 1
    include_nominal: bool = False

    def __post_init__(self):
        object.__setattr__(self, "entries", tuple(sorted(self.entries, key=lambda e: e.name)))
        if self.samples < 1 or self.check_samples < 1:
            raise ScenarioError("spread: samples and check_samples must be >= 1")
        if self.check_seed == self.seed:
            raise ScenarioError("spread: check_seed must differ from seed (a fresh set)")
        fields = [f for e in self.entries for f in e.fields]
        twice = sorted({f for f in fields if fields.count(f) > 1})
        if twice:
            raise ScenarioError(f"spread: {twice} varied by more than one entry")

    def check(self, plant: PlantConfig, where: str = "spread") -> None:
        """ScenarioError unless every draw gives a valid plant: each field's extremes
        are tried, and fs >= fc must hold whatever fc and fs are drawn."""
        for e in self.entries:
            zero = [f for f in e.fields if e.relative and getattr(plant, f) == 0.0]
            if zero:
                raise ScenarioError(
                    f"{where}: {e.name}: {zero} is 0 on the nominal plant, so a relative "
                    "spread varies nothing (give low and high)"
                )
        ranges = {f: e.value_range(f, plant) for e in self.entries for f in e.fields}
        group = {f: e.name for e in self.entries if e.relative for f in e.fields}
        together = "fc" in group and group.get("fc") == group.get("fs")
        fc_hi = ranges.get("fc", (plant.fc, plant.fc))[1]
        fs_lo = ranges.get("fs", (plant.fs, plant.fs))[0]
        if not together and fs_lo < fc_hi:
            raise ScenarioError(
                f"{where}: fs can be drawn below fc ({fs_lo:g} < {fc_hi:g} N*m): narrow "
                'them or vary both in one relative entry (fields = ["fc", "fs"])'
            )
        for name, (lo, hi) in ranges.items():
            for value in (lo, hi):
                try:
                    plant.replace(**{name: value})
                except ValueError as err:
                    raise ScenarioError(
                        f"{where}: {name} = {value:g} can be drawn: {err}"
                    ) from None

    def variations(
        self, plant: PlantConfig, samples: int | None = None, seed: int | None = None
    ) -> tuple[PlantConfig, ...]:
        """The plant's variations (``samples``, ``seed``: default the spread's own)."""
        n = self.samples if samples is None else int(samples)
        seed = self.seed if seed is None else int(seed)
        self.check(plant)
        out = []
        for v in range(n):
            if v == 0 and self.include_nominal:
                out.append(plant)
                continue
            rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(v,)))
            values = {}
            for e in self.entries:
                draw = e.draw(rng, getattr(plant, e.fields[0]))  # a group shares one
                for f in e.fields:
                    values[f] = getattr(plant, f) * draw if e.relative else draw
            values["noise_seed"] = int(rng.integers(0, 2**31))
            try:
                out.append(plant.replace(**values))
            except ValueError as err:
                raise ScenarioError(f"spread: variation {v} (seed {seed}): {err}") from None
        return tuple(out)


AGGREGATES = ("worst", "mean")
#: ``linear``: model.md's rule (a linear ESO failing Routh-Hurwitz scores worst, a
#: nonlinear one failing the small-signal test runs and is counted); ``constraint``:
#: every ESO failing its test scores worst; ``warning``: none is screened.
SCREENINGS = ("linear", "constraint", "warning")


@dataclass(frozen=True)
class RobustScoring:
    """How a candidate is scored over a set of plant variations.

    Per variation: ITAE (rad s^2) plus ``voltage_penalty`` (rad s^2 per V s) times the
    integral of the commanded voltage beyond ``penalty_above`` (V; None: the tuned
    controller's voltage_limit), ``max(|u_cmd| - penalty_above, 0)`` over the episode.
    ``aggregate`` takes the worst or the mean of the variations' scores.
    """

    aggregate: str = "worst"
    screening: str = "linear"
    voltage_penalty: float = 0.0
    penalty_above: float | None = None

    def __post_init__(self):
        if self.aggregate not in AGGREGATES:
            raise ScenarioError(
                f"robust: aggregate must be one of {AGGREGATES}, got {self.aggregate!r}"
            )
        if self.screening not in SCREENINGS:
            raise ScenarioError(
                f"robust: screening must be one of {SCREENINGS}, got {self.screening!r}"
            )
        if not (math.isfinite(self.voltage_penalty) and self.voltage_penalty >= 0):
            raise ScenarioError(f"robust: voltage_penalty must be >= 0, got {self.voltage_penalty}")
        if self.penalty_above is not None and not self.penalty_above >= 0:
            raise ScenarioError(f"robust: penalty_above must be >= 0 V, got {self.penalty_above}")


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
    pso: PSOSettings | None = None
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

    def batch(self, duration: float | None = None, candidates=None) -> sim.Batch:
        """Kernel arrays for the candidates (all by default) over ``duration``."""
        cands = self.candidates if candidates is None else candidates
        n = self.n_samples(duration)
        ref = self.reference.series(n, self.sample_time)
        return sim.make_batch(
            self.plant, [c.controller for c in cands], ref, n, initial_angle=self.reference.initial
        )

    def simulate(
        self, duration: float | None = None, record_state: bool = False, candidates=None
    ) -> sim.Traces:
        """Traces of every candidate (or those given) over ``duration`` (s)."""
        cands = self.candidates if candidates is None else candidates
        return sim.run_traces(
            self.batch(duration, cands), record_state, labels=[c.label for c in cands]
        )


def _check_keys(table: dict, allowed, where: str):
    unknown = set(table) - set(allowed)
    if unknown:
        raise ScenarioError(f"{where}: unknown entries {sorted(unknown)}")


def _make(cls, values: dict, where: str):
    """``cls(**values)``, its refusal a ScenarioError naming ``where``."""
    try:
        return cls(**values)
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"{where}: {err}") from None


def _reference(table: dict, source: str) -> Reference:
    where = f"{source} [reference]"
    ref = to_si(table, where)
    _check_keys(ref, {"mode", "target", "rate", "initial"}, where)
    return Reference(**ref)


def _plant(table: dict, units: str, limit: float, source: str) -> PlantConfig:
    """The [plant] table in the scenario's units; the driver limit is the scenario's
    voltage_limit unless the table gives U0."""
    values = to_si(table, f"{source} [plant]")
    values["model_units"] = units
    values.setdefault("U0", limit if math.isfinite(limit) else NO_LIMIT_U0)
    return _make(PlantConfig, values, f"{source} [plant]")


def _candidates(data: dict, base: dict, source: str) -> tuple[Candidate, ...]:
    """[[candidates]], then one per [sweep] value, else the [controller] table alone."""
    cands = []
    for j, entry in enumerate(data.get("candidates", [])):
        where = f"{source} [[candidates]] #{j + 1}"
        entry = to_si(entry, where)
        key = entry.pop("key", f"c{j + 1}")
        label = entry.pop("label", key)
        cands.append(Candidate(key, label, _make(ControllerConfig, {**base, **entry}, where)))
    if "sweep" in data:
        sw = data["sweep"]
        _check_keys(sw, {"parameter", "values", "label"}, f"{source} [sweep]")
        name = sw["parameter"]
        fmt = sw.get("label", name + " = {value:g}")
        for value in sw["values"]:
            where = f"{source} [sweep] {name}={value}"
            cfg = _make(ControllerConfig, {**base, name: value}, where)
            cands.append(Candidate(f"{name}={value:g}", fmt.format(value=value), cfg))
    if not cands:
        cfg = _make(ControllerConfig, base, f"{source} [controller]")
        cands.append(Candidate("base", "controller", cfg))
    keys = [c.key for c in cands]
    if len(set(keys)) != len(keys):
        raise ScenarioError(f"{source}: candidate keys repeat: {keys}")
    return tuple(cands)


def _pso(table: dict | None, cands: tuple[Candidate, ...], source: str):
    """(PSOSettings or None, the scenario's own [pso] entries: tune, durations)."""
    if table is None:
        return None, {}
    table = dict(table)
    extra = {k: table.pop(k) for k in _PSO_EXTRA if k in table}
    _check_keys(table, {f.name for f in dataclasses.fields(PSOSettings)}, f"{source} [pso]")
    pso = _make(PSOSettings, table, f"{source} [pso]")
    extra.setdefault("tune", cands[-1].key)
    if extra["tune"] not in [c.key for c in cands]:
        raise ScenarioError(f"{source} [pso]: tune = {extra['tune']!r} is no candidate")
    return pso, extra


def _number(value, where: str, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(f"{where}: {name} must be a finite number, got {value!r}")
    return float(value)


def _spread_entry(name: str, spec, where: str) -> SpreadEntry:
    """One [spread] entry: ``name = { relative = r }``, ``{ low = a, high = b }``, or
    ``dist = "normal"`` with ``relative`` (sd as a share) or ``sd`` [, mean, low, high].
    A ``_deg``/``_deg_s`` name converts its absolute numbers to rad, rad/s."""
    where = f"{where} {name}"
    if not isinstance(spec, dict):
        raise ScenarioError(f"{where}: expected a table such as {{ relative = 0.2 }}, got {spec!r}")
    _check_keys(spec, _ENTRY_KEYS, where)
    dist = spec.get("dist", "uniform")
    if dist not in ("uniform", "normal"):
        raise ScenarioError(f"{where}: dist must be uniform or normal, got {dist!r}")
    convert, field_name = float, name
    for suffix in ("_deg_s", "_deg"):
        if name.endswith(suffix):
            convert, field_name = math.radians, name[: -len(suffix)]
            break
    fields = spec.get("fields", [field_name])
    if not isinstance(fields, list) or not fields or not all(isinstance(f, str) for f in fields):
        raise ScenarioError(f"{where}: fields must be a non-empty list of plant parameter names")
    for f in fields:
        if f not in SPREAD_FIELDS:
            known = ", ".join(SPREAD_FIELDS)
            raise ScenarioError(f"{where}: {f!r} is no plant parameter to vary (one of {known})")
    numbers = ("relative", "low", "high", "mean", "sd")
    num = {k: _number(spec[k], where, k) for k in numbers if k in spec}
    if "relative" in num:
        if set(num) - {"relative"}:
            raise ScenarioError(f"{where}: relative takes no low, high, mean or sd")
        r = num["relative"]
        if not r > 0:
            raise ScenarioError(f"{where}: relative must be > 0, got {r:g}")
        if dist == "uniform":
            return SpreadEntry(name, tuple(fields), dist, True, 1.0 - r, 1.0 + r)
        return SpreadEntry(name, tuple(fields), dist, True, -math.inf, math.inf, None, r)
    if len(fields) > 1:
        raise ScenarioError(f"{where}: a group of fields is scaled together: give relative")
    num = {k: convert(v) for k, v in num.items()}
    if dist == "uniform":
        if "low" not in num or "high" not in num or set(num) - {"low", "high"}:
            raise ScenarioError(f"{where}: a uniform spread takes relative, or low and high")
        low, high, sd = num["low"], num["high"], 0.0
    else:
        if "sd" not in num or not num["sd"] > 0:
            raise ScenarioError(f"{where}: a normal spread takes relative, or sd > 0")
        low, high, sd = num.get("low", -math.inf), num.get("high", math.inf), num["sd"]
    if not low < high:
        raise ScenarioError(f"{where}: low ({low:g}) must be below high ({high:g})")
    return SpreadEntry(name, tuple(fields), dist, False, low, high, num.get("mean"), sd)


def _spread(table: dict | None, plant: PlantConfig, source: str) -> Spread | None:
    """The [spread] table, checked against the scenario's plant (every draw is valid)."""
    if table is None:
        return None
    where = f"{source} [spread]"
    control = {k: table[k] for k in _SPREAD_CONTROL if k in table}
    for key, value in control.items():
        flag = key == "include_nominal"
        if isinstance(value, bool) != flag or not isinstance(value, int):
            kind = "true or false" if flag else "an integer"
            raise ScenarioError(f"{where}: {key} must be {kind}, got {value!r}")
    if "seed" in control and "check_seed" not in control:
        control["check_seed"] = control["seed"] + 1  # a fresh set unless told otherwise
    entries = [_spread_entry(k, v, where) for k, v in table.items() if k not in _SPREAD_CONTROL]
    if not entries:
        raise ScenarioError(f"{where}: no parameter to vary")
    spread = _make(Spread, {"entries": tuple(entries), **control}, where)
    spread.check(plant, where)
    return spread


def _robust(table: dict | None, spread: Spread | None, source: str) -> RobustScoring | None:
    """The [robust] table (defaults where a [spread] has none); it needs a [spread]."""
    where = f"{source} [robust]"
    if table is None:
        return None if spread is None else RobustScoring()
    if spread is None:
        raise ScenarioError(f"{where}: scores over variations, but the file has no [spread]")
    values = to_si(table, where)
    _check_keys(values, {f.name for f in dataclasses.fields(RobustScoring)}, where)
    return _make(RobustScoring, values, where)


def _extended(data: dict, source: str, folder: Path | None, seen: tuple = ()) -> dict:
    """``data`` laid over the scenario it ``extends``: its tables update the base's
    tables entry by entry; other values (and lists such as [[candidates]]) replace."""
    name = data["extends"]
    if not isinstance(name, str):
        raise ScenarioError(f"{source}: extends must be a scenario name or path, got {name!r}")
    if name in seen:
        raise ScenarioError(f"{source}: extends goes round in a circle: {[*seen, name]}")
    base, base_source, base_folder = _read(name, folder)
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
    _check_keys(data, _TOP_KEYS, source)
    if "extends" in data:
        data = _extended(data, source, folder)
        _check_keys(data, _TOP_KEYS, source)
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
    spread = _spread(data.get("spread"), plant, source)
    robust = _robust(data.get("robust"), spread, source)
    variants = {k: tuple(v) for k, v in data.get("variants", {}).items()}
    _check_keys(variants, VARIANT_KEYS, f"{source} [variants]")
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
