"""The report's sections for the sweeps S1-S3: figures, metric tables and the paper's
Table 2 beside ours."""

from __future__ import annotations

import math
from pathlib import Path

from theodolite_common.metrics import in_degrees

from . import figures as plots
from .study import DEG, PAPER_TABLE2, fnum, limit_name, variant_name


def metric_table(rows: list[tuple[str, dict]], extra_cols: tuple = ()) -> list[str]:
    head = [
        "candidate",
        *extra_cols,
        "conv. (s)",
        "overshoot (%)",
        "peak t (s)",
        "steady err (°)",
        "max |yr−θ| (°)",
        "max |v1−θ| (°)",
        "max u cmd (V)",
        "max ω (°/s)",
        "chatter (V/s)",
        "ITAE (deg·s²)",
    ]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, m in rows:
        d = in_degrees(m)
        cells = label if isinstance(label, list) else [label]
        vals = [
            d["convergence_time"],
            d["overshoot"],
            d["peak_time"],
            d["steady_error"],
            d["max_tracking_error"],
            d.get("max_profile_error", math.nan),
            d["max_control"],
            d["max_velocity"],
            d["voltage_chatter"],
            d["itae"],
        ]
        out.append("| " + " | ".join([*cells, *(fnum(v) for v in vals)]) + " |")
    return out


def figure(md: list[str], name: str, caption: str):
    md += [f"![{caption}]({name})", "", f"*{caption}*", ""]


def write_sweep_section(md: list[str], out: Path, name: str, runs: dict):
    sc0 = next(iter(runs.values())).scenario
    md += [f"## {name}: {sc0.title} (paper {sc0.figure})", ""]
    ref = sc0.reference
    md += [
        f"Reference: {ref.mode} to {ref.target * DEG:g}°"
        + (f" at {ref.rate * DEG:g} °/s" if ref.mode == "ramp" else "")
        + f", {next(iter(runs.values())).traces.t[-1] + sc0.sample_time:g} s episodes. "
        f"Candidates: {', '.join(sc0.labels)}. Solid lines: no voltage limit (as the "
        "paper's figures); dashed: limited to ±9 V (controller and driver).",
        "",
    ]
    pairs = sorted({(u, f) for u, f, _ in runs})
    for units, friction in pairs:
        lims = sorted(
            {lim for u, f, lim in runs if (u, f) == (units, friction)}, key=lambda x: -x
        )  # inf first
        fig = f"{name}_{units}_{friction}.png"
        plots.sweep_figure(
            out / fig,
            f"{name} ({sc0.figure}): {variant_name(units, friction)}",
            [(limit_name(lim), runs[(units, friction, lim)].traces) for lim in lims],
            sc0.labels,
        )
        figure(md, fig, f"{name}, {variant_name(units, friction)}: solid no limit, dashed ±9 V")
    for units in sorted({u for u, _, _ in runs}):
        md += [
            f"**{name} metrics, {units} units** (θ the true angle; steady error over the "
            "last 10 %; chatter of the applied voltage's fast part):",
            "",
        ]
        rows = []
        for (u, f, lim), run in sorted(runs.items(), key=lambda kv: (kv[0][1], -kv[0][2])):
            if u != units:
                continue
            for label, m in zip(run.scenario.labels, run.metrics, strict=True):
                rows.append(([label, f, limit_name(lim)], m))
        md += metric_table(rows, ("friction", "limit")) + [""]


def write_table2(md: list[str], runs: dict):
    md += ["### Table 2 of the paper beside ours (paper units, no limit)", ""]
    for friction in ("stick", "slide"):
        run = runs.get(("paper", friction, math.inf))
        if run is None:
            continue
        md += [
            f"**{friction} friction**",
            "",
            "| r | max vel. paper (°/s) | ours | conv. paper (s) | ours | max err. paper "
            "(°) | ours max\\|yr−θ\\| | ours max\\|v1−θ\\| | max control paper (V) | ours |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for m, (r, p) in zip(run.metrics, PAPER_TABLE2.items(), strict=True):
            d = in_degrees(m)
            md.append(
                f"| {r:g} | {p[0]:g} | {fnum(d['max_velocity'])} | {p[1]:g} | "
                f"{fnum(d['convergence_time'])} | {p[2]:g} | "
                f"{fnum(d['max_tracking_error'])} | {fnum(d['max_profile_error'])} | "
                f"{p[3]:g} | {fnum(d['max_control'])} |"
            )
        md.append("")
