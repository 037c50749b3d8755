"""The report's loop-margins section: gain and phase margin, crossover, bandwidth and
sensitivity peak of S1's and S2's gain sets on the plant's linear part
(pso_tuner.analysis), without and with one sample of computation delay."""

from __future__ import annotations

import math

from pso_tuner import analysis, scenario

from .study import fnum

#: the scenarios whose gain sets have a linear(ised) model: S3 varies the TD only
#: (its loop is S2's), S4's NTSM has none
SCENARIOS = ("S1", "S2")


def _db(x: float) -> str:
    return "∞" if math.isinf(x) else f"{20 * math.log10(x):.2f}"


def margin_rows(names=SCENARIOS, points: int = 20000) -> list[dict]:
    """One row per scenario, gain set and delay (0, 1): the figures of
    :class:`pso_tuner.analysis.Margins` (``points``: its frequency grid)."""
    rows = []
    for name in names:
        sc = scenario.load(name)
        for cand in sc.candidates:
            for delay in (0, 1):
                m = analysis.analyse(sc.plant, cand.controller, delay, points)
                rows.append({"scenario": name, "label": cand.label, "delay": delay, "m": m})
    return rows


def write_margins_section(md: list[str], names, quick: bool = False) -> None:
    names = [n for n in SCENARIOS if n in names]
    if not names:
        return
    rows = margin_rows(names, 2000 if quick else 20000)
    md += [
        "## Loop margins of S1's and S2's gain sets",
        "",
        "The controller as the node runs it (ESO update, then the law) on the plant's "
        "linear part (motor and viscous friction; no friction, ripple or quantisation), in "
        "discrete time with T = 1 ms and a zero-order hold, the loop broken at the plant "
        "input (`theodolite-analyze`, `pso_tuner.analysis`). These gain sets use fal "
        "with α ≠ 1, so the figures are of the **small-signal linearisation** (fal's "
        "linear-region gains, |e| < δ): they hold for small errors around the reference, "
        "not for the large ones a step starts with. Delay 1: one more sample between the "
        "measurement and the voltage.",
        "",
        "| scenario | gain set | delay | gain margin (dB) | phase margin (°) | crossover "
        "(rad/s) | bandwidth (rad/s) | Ms (dB) | closed loop |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        m = r["m"]
        md.append(
            f"| {r['scenario']} | {r['label']} | {r['delay']} | {_db(m.gain_margin)} | "
            f"{fnum(m.phase_margin)} | {fnum(m.crossover)} | {fnum(m.bandwidth)} | "
            f"{_db(m.sensitivity_peak)} | {'stable' if m.stable else 'UNSTABLE'} |"
        )
    worst = min(rows, key=lambda r: r["m"].phase_margin)
    md += [
        "",
        f"The smallest phase margin is {fnum(worst['m'].phase_margin)}° "
        f"({worst['scenario']}, {worst['label']}, delay {worst['delay']}).",
        "",
    ]
