"""The report's section for S4: the PSO, Figs. 9 and 10, the metrics, the observer
stability tests, the long episode and the load step."""

from __future__ import annotations

from pathlib import Path

from pso_tuner.scenario import Scenario

from . import figures as plots
from .runs import pso_episode_itae
from .study import DEG, LOAD_STEP, Mode, fnum, variant_name
from .sweep_sections import figure, metric_table


def write_s4_section(md: list[str], out: Path, sc: Scenario, s4: dict, mode: Mode):
    md += [f"## S4: {sc.title} (paper {sc.figure})", ""]
    pso_table(md, sc, s4, mode)
    pso_figures(md, out, s4)
    metrics_tables(md, s4)
    stability_table(md, s4)
    long_episode(md, out, sc, s4, mode)
    load_table(md, s4)


def pso_table(md: list[str], sc: Scenario, s4: dict, mode: Mode):
    s = next(iter(s4.values())).result.settings
    md += [
        f"PSO: G = {s.iterations} iterations, m = {s.particles} particles, D = "
        f"{s.dimensions} ({', '.join(s.parameters)}), ω = {s.inertia}, c1 = {s.c1}, "
        f"c2 = {s.c2}, bounds {list(zip(s.lower, s.upper, strict=True))}, velocity clamp "
        f"{s.velocity_fraction:.0%} of the range, seed {s.seed}; fitness ITAE of the encoder "
        "angle y (what the controller reads; e = yr − y as in model.md) over a "
        f"{mode.pso_duration or sc.pso_duration:g} s episode of the "
        f"{abs(sc.reference.target - sc.reference.initial) * DEG:g}° step (nonlinear ESO: "
        "the stability test only warns).",
        "",
        "| variant | best β1 | β2 | β3 | best W (deg·s²) | paper's gains W (deg·s²) "
        "| episodes (stopped early) | small-signal unstable candidates "
        "| tuned observer stable? | wall time (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (units, friction), run in s4.items():
        r = run.result
        md.append(
            f"| {variant_name(units, friction)} | {r.best[0]:.4f} | {r.best[1]:.4f} | "
            f"{r.best[2]:.4f} | {fnum(r.best_fitness * DEG, 4)} | "
            f"{fnum(pso_episode_itae(run, 'proposed') * DEG, 4)} | {r.info['simulated']} "
            f"({r.info['pruned']}) | {r.info['small_signal_unstable']} | "
            f"{'yes' if r.info['observer_stable'] else 'no (small-signal test fails)'} | "
            f"{r.wall_time:.1f} |"
        )
    md += [
        "",
        "Wall times are from a machine shared with other jobs; [SPEED.md](SPEED.md) has the "
        "benchmark. An episode stops early once it is sure to score worse than its "
        "particle's best (exact: the swarm moves as without it).",
        "",
    ]


def pso_figures(md: list[str], out: Path, s4: dict):
    panels = {}
    for (u, f), run in s4.items():
        panels.setdefault(f"{u} units", {})[f"{f} friction"] = run.result.history * DEG
    plots.pso_history_figure(out / "S4_fig9_pso.png", panels, "best W (deg·s²)")
    figure(md, "S4_fig9_pso.png", "Fig. 9: best ITAE per PSO iteration, each variant")
    for (units, friction), run in s4.items():
        fig = f"S4_fig10_{units}_{friction}.png"
        plots.compare_figure(
            out / fig, f"S4 (Fig. 10): {variant_name(units, friction)}, ±9 V", run.traces
        )
        figure(md, fig, f"Fig. 10, {variant_name(units, friction)}")


def metrics_tables(md: list[str], s4: dict):
    any_run = next(iter(s4.values()))
    length = any_run.traces.t[-1] + any_run.scenario.sample_time
    for units in sorted({u for u, _ in s4}):
        md += [f"**S4 metrics, {units} units, {fnum(length)} s episodes, ±9 V:**", ""]
        rows = []
        for (u, f), run in s4.items():
            if u == units:
                rows += [
                    ([c.label, f], m)
                    for c, m in zip(run.scenario.candidates, run.metrics, strict=True)
                ]
        md += metric_table(rows, ("friction",)) + [""]


def stability_table(md: list[str], s4: dict):
    delta = next(iter(s4.values())).scenario.candidate("proposed").controller.delta
    md += [
        "### Observer stability (Routh-Hurwitz)",
        "",
        "Linear test: β1β2 > β3. Small-signal test: the same on fal's gains near e = 0, "
        f"β2·δ^(−1/2) and β3·δ^(−3/4) (δ = {delta:g}). Margin = β1β2/β3 (> 1 passes).",
        "",
        "| gains | β1 | β2 | β3 | linear margin | linear | small-signal margin | small-signal |",
        "|---|---|---|---|---|---|---|---|",
    ]
    seen = set()
    for (units, friction), run in s4.items():
        for c in run.scenario.candidates:
            t = run.stability[c.key]
            name = c.label if c.key != "pso" else f"{c.label} ({variant_name(units, friction)})"
            if (name, t["beta"]) in seen:
                continue
            seen.add((name, t["beta"]))
            md.append(
                f"| {name} | {t['beta'][0]:.4f} | {t['beta'][1]:.4f} | "
                f"{t['beta'][2]:.4f} | {t['linear_margin']:.3f} | "
                f"{'pass' if t['linear_pass'] else 'fail'} | "
                f"{t['small_signal_margin']:.3f} | "
                f"{'pass' if t['small_signal_pass'] else 'fail'} |"
            )
    md.append("")


def long_episode(md: list[str], out: Path, sc: Scenario, s4: dict, mode: Mode):
    long_d = mode.long_duration or sc.long_duration
    md += [
        f"### Long episode ({long_d:g} s, tuned on {mode.pso_duration or sc.pso_duration:g} s)",
        "",
        "Mean |yr − θ| (°) in consecutive windows:",
        "",
    ]
    edges = [f"{a:g}–{b:g} s" for a, b, _ in next(iter(s4.values())).long_windows[0]]
    md += ["| variant | candidate | " + " | ".join(edges) + " |", "|---|---|" + "---|" * len(edges)]
    panels = {}
    for (units, friction), run in s4.items():
        for c, rows in zip(run.scenario.candidates, run.long_windows, strict=True):
            md.append(
                f"| {variant_name(units, friction)} | {c.label} | "
                + " | ".join(fnum(e * DEG) for _, _, e in rows)
                + " |"
            )
        panels[variant_name(units, friction)] = run.long_traces
    md.append("")
    plots.long_run_figure(out / "S4_long.png", panels, long_d)
    figure(md, "S4_long.png", f"S4 over {long_d:g} s: |error| of each law, log scale")


def load_table(md: list[str], s4: dict):
    loaded = [(f, run) for (u, f), run in s4.items() if run.load_traces is not None]
    if not loaded:
        return
    step_at = loaded[0][1].load_metrics[0]["load_step_time"]
    md += [
        f"### Load variation: {LOAD_STEP['load_step_torque']} N·m load step at "
        f"t = {step_at:g} s (paper units)",
        "",
        "| friction | candidate | max error after the step (°) | steady error (°) |",
        "|---|---|---|---|",
    ]
    for f, run in loaded:
        for c, m in zip(run.scenario.candidates, run.load_metrics, strict=True):
            md.append(
                f"| {f} | {c.label} | {fnum(m['max_error_after_load'] * DEG)} | "
                f"{fnum(m['steady_error'] * DEG)} |"
            )
    md.append("")
