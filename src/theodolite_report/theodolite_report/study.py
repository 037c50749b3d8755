"""What the study runs and how its numbers are printed: scenarios, the paper's own
numbers that are not a claim's, run lengths (full or quick) and number formatting."""

from __future__ import annotations

import math
from dataclasses import dataclass

DEG = 180.0 / math.pi
SWEEPS = ("S1", "S2", "S3")
ALL_SCENARIOS = (*SWEEPS, "S4")
FRICTIONS = ("stick", "slide")
#: The ESO gains the paper's PSO found (S4).
PAPER_GAINS = (31.2358, 141.5187, 6579.2368)
#: Paper Table 2 (S3): r -> (max velocity deg/s, convergence s, max error deg, max V).
PAPER_TABLE2 = {
    0.2: (0.548, 16.5, 1.18, 7.37),
    1.0: (1.091, 14.0, 0.66, 8.85),
    5.0: (1.802, 5.0, 0.446, 12.16),
    10.0: (2.342, 5.0, 0.423, 15.32),
    20.0: (3.133, 5.0, 0.405, 19.705),
}
#: Relative distance within which a number counts as the paper's ("≈").
CLOSE = 0.15
#: The load step of the disturbance check (the paper's "load variation" is unspecified).
LOAD_STEP = {"load_step_time": 25.0, "load_step_torque": 0.5}  # s, N*m


@dataclass(frozen=True)
class Mode:
    """How long everything runs: the full study, or the quick smoke run."""

    quick: bool = False
    sweep_duration: float | None = None  # None: the scenario's own
    s4_duration: float | None = None
    pso_iterations: int | None = None
    pso_particles: int | None = None
    pso_duration: float | None = None
    long_duration: float | None = None


FULL = Mode()
QUICK = Mode(
    quick=True,
    sweep_duration=1.5,
    s4_duration=1.5,
    pso_iterations=3,
    pso_particles=4,
    pso_duration=0.3,
    long_duration=3.0,
)


def limit_name(v: float) -> str:
    return "no limit" if math.isinf(v) else f"±{v:g} V"


def variant_name(units: str, friction: str, limit: float | None = None) -> str:
    out = f"{units} units, {friction}"
    return out if limit is None else f"{out}, {limit_name(limit)}"


def fnum(x: float, digits: int = 3) -> str:
    """A number for a table: NaN (never converged) as 'n.c.', else ``digits`` sig."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n.c."
    if isinstance(x, float) and math.isinf(x):
        return "∞"
    if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
        return f"{x:.{max(1, digits - 1)}e}"
    return f"{x:.{digits}g}"


def flist(values, unit: str = "", scale: float = 1.0) -> str:
    """Numbers joined by commas, with one unit after the last."""
    return ", ".join(fnum(x * scale) for x in values) + (f" {unit}" if unit else "")


def span(values, digits: int = 2) -> str:
    """The range of some numbers, 'a–b' (or one number when they agree to print)."""
    finite = [x for x in values if math.isfinite(x)]
    if not finite:
        return "n.c."
    lo, hi = fnum(min(finite), digits), fnum(max(finite), digits)
    return lo if lo == hi else f"{lo}–{hi}"


def and_list(items) -> str:
    items = list(items)
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]
