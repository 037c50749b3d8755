"""A plant's spread and how a candidate is scored over it: a scenario's [spread] and
[robust] tables.

:class:`Spread` draws variations of a nominal plant (:meth:`Spread.variations`), each
quantity by a :class:`SpreadEntry`; :class:`RobustScoring` says how a candidate's
scores over them combine (:mod:`robust` runs them). :func:`spread_table` and
:func:`robust_table` read the tables, in SI, checked against the scenario's plant.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from theodolite_plant.config import SCHEMA as PLANT_SCHEMA
from theodolite_plant.config import PlantConfig

from .scenario_tables import ScenarioError, check_keys, make, to_si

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
    check_keys(spec, _ENTRY_KEYS, where)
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


def spread_table(table: dict | None, plant: PlantConfig, source: str) -> Spread | None:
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
    spread = make(Spread, {"entries": tuple(entries), **control}, where)
    spread.check(plant, where)
    return spread


def robust_table(table: dict | None, spread: Spread | None, source: str) -> RobustScoring | None:
    """The [robust] table (defaults where a [spread] has none); it needs a [spread]."""
    where = f"{source} [robust]"
    if table is None:
        return None if spread is None else RobustScoring()
    if spread is None:
        raise ScenarioError(f"{where}: scores over variations, but the file has no [spread]")
    values = to_si(table, where)
    check_keys(values, {f.name for f in dataclasses.fields(RobustScoring)}, where)
    return make(RobustScoring, values, where)
