"""What a commissioning writes: ``commission.json`` (every number), ``COMMISSION.md``
(the page) and its figures, each drawn from the numbers of this run: the fit
(:func:`identify_tool.plot_fit`), the spread's draws, start against tuned gains on
the fitted plant, the fresh draws' ITAE and, where the law has a linear model, the
loop gain's Bode plot with its margins."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from theodolite_common.outputs import finite_json, replacing

from . import analysis
from .commission import Problem

DEG = 180.0 / math.pi
#: drawn in % of the fitted value (the others, offsets and phases, as values)
RELATIVE = ("J", "kv", "fc", "fs", "omega_s", "ripple_amplitude", "encoder_noise")


def _save(fig, plt, out: Path) -> None:
    fig.tight_layout()
    with replacing(out) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def spread_figure(p: Problem, out: Path) -> None:
    """Each varied parameter's draws (tuning set and fresh set), in % of the fitted value."""
    from theodolite_bag.plot import _plt

    plt = _plt()
    fields = [f for e in p.spread.entries for f in e.fields]
    tuning = p.spread.variations(p.plant)
    fresh = p.spread.variations(p.plant, p.spread.check_samples, p.spread.check_seed)
    cols = min(4, max(1, len(fields)))
    rows = max(1, math.ceil(len(fields) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
    for ax, name in zip(axes.flat, fields, strict=False):
        nominal = getattr(p.plant, name)
        share = name in RELATIVE and nominal > 0  # an offset or a phase: its value
        for label, plants, style in (("tuning", tuning, "o"), ("fresh", fresh, "x")):
            v = np.array([getattr(q, name) for q in plants])
            y = 100 * (v / nominal - 1) if share else v
            ax.plot(np.arange(len(v)), y, style, ms=3, label=f"{label} ({len(v)})")
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("% off the fitted value" if share else "value (SI)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    for ax in list(axes.flat)[len(fields) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle("the robust scenario: each variation's parameters", fontsize=10)
    _save(fig, plt, out)


def step_figure(p: Problem, tr, out: Path) -> None:
    """Start and tuned gains on the fitted plant: angle, error and voltage."""
    from theodolite_bag.plot import _plt

    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    axes[0].plot(tr.t, tr.v[0] * DEG, "k:", lw=0.8, label="reference")
    for i, label in enumerate(("start gains", "tuned gains")):
        axes[0].plot(tr.t, tr.y[i] * DEG, lw=0.9, label=label)
        axes[1].plot(tr.t, (tr.v[i] - tr.y[i]) * DEG * 3600, lw=0.9, label=label)
        axes[2].plot(tr.t, tr.u_cmd[i], lw=0.6, label=label)
    axes[0].set_ylabel("angle (deg)")
    axes[1].set_ylabel("error (arcsec)")
    axes[2].set_ylabel("command (V)")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[0].set_title(f"{p.scenario.id} episode on the fitted plant: before and after", fontsize=10)
    _save(fig, plt, out)


def itae_figure(checked: dict, out: Path) -> None:
    """ITAE of start and tuned gains on each fresh variation (log scale)."""
    from theodolite_bag.plot import _plt

    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3.6))
    for label in ("before", "after"):
        w = np.array(checked[label]["itae_fresh"])
        ax.semilogy(np.arange(len(w)), w, "o-", ms=3, lw=0.6, label=f"{label}: worst {w.max():.4g}")
    ax.set_xlabel("fresh variation")
    ax.set_ylabel("ITAE (rad s^2)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("ITAE over fresh draws of the spread: start against tuned gains", fontsize=10)
    _save(fig, plt, out)


def margin_figure(p: Problem, tuned, out: Path) -> None:
    """Bode plot of the loop gain L on the fitted plant, start and tuned gains."""
    from theodolite_bag.plot import _plt

    plt = _plt()
    w = np.geomspace(0.1, math.pi / p.plant.sample_time * 0.99, 600)
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for label, cfg in (("start", p.base), ("tuned", tuned)):
        L = analysis.loop_gain(p.plant, cfg, p.margins.delay)
        r = analysis.frequency_response(L, w)
        m = analysis.analyse(p.plant, cfg, p.margins.delay)
        gm = 20 * math.log10(m.gain_margin) if math.isfinite(m.gain_margin) else math.inf
        text = f"{label}: GM {gm:.1f} dB, PM {m.phase_margin:.1f} deg"
        axes[0].semilogx(w, 20 * np.log10(np.abs(r)), lw=0.9, label=text)
        axes[1].semilogx(w, np.degrees(np.unwrap(np.angle(r))), lw=0.9, label=text)
    axes[0].axhline(0, color="k", lw=0.5)
    axes[1].axhline(-180, color="k", lw=0.5)
    axes[0].set_ylabel("|L| (dB)")
    axes[1].set_ylabel("phase L (deg)")
    axes[1].set_xlabel("frequency (rad/s)")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title(
        f"loop gain on the fitted plant (delay {p.margins.delay} sample); required: "
        f"GM >= {p.margins.gain_margin_db:g} dB, PM >= {p.margins.phase_margin_deg:g} deg",
        fontsize=10,
    )
    _save(fig, plt, out)


def _num(x: float) -> str:
    return f"{x:.6g}"


def _fit_section(s: dict, figures: dict) -> list[str]:
    ident = s["identify"]
    lines = ["## 1. The fit", "", f"± is 1 sigma ({ident['how_sigma']}).", ""]
    lines += ["| parameter | estimate | ± (1 sigma) |", "|---|---|---|"]
    for k, v in ident["values"].items():
        sig = ident["sigma"].get(k)
        shown = "not identified" if k in ident["unidentified"] else (_num(sig) if sig else "")
        lines.append(f"| {k} | {_num(v)} | {shown} |")
    lines += [f"- not identifiable: {k}: {why}" for k, why in ident["unidentified"].items()]
    return lines + ["", f"![fit]({figures['fit']})"]


def _spread_section(s: dict, figures: dict) -> list[str]:
    sp = s["spread"]
    return [
        "## 2. The spread",
        "",
        *[f"- {n}" for n in sp["notes"]],
        "",
        f"{sp['samples']} variations (seed {sp['seed']}, the first the fitted plant) for the "
        f"tuning, {sp['check_samples']} fresh ones (seed {sp['check_seed']}) for the check.",
        "",
        f"![spread]({figures['spread']})",
    ]


def _tune_section(s: dict) -> list[str]:
    t = s["tune"]
    lines = ["## 3. The tuning", "", "| gain | start | tuned | box |", "|---|---|---|---|"]
    for k, (lo, hi) in t["box"].items():
        lines.append(f"| {k} | {_num(t['start'][k])} | {_num(t['tuned'][k])} | {lo:g}..{hi:g} |")
    return lines + [
        "",
        f"Worst ITAE over the tuning variations {_num(t['best_worst_itae'])} rad s^2; "
        f"{t['wall_time']:.1f} s. {t.get('agreement') or ''}",
    ]


def _check_section(s: dict, figures: dict) -> list[str]:
    ch = s["check"]
    lines = ["## 4. The check", "", "| | start gains | tuned gains |", "|---|---|---|"]
    for key, label in (
        ("itae_fitted", "ITAE on the fitted plant (rad s^2)"),
        ("itae_fresh_worst", "worst ITAE, fresh draws"),
        ("itae_fresh_median", "median ITAE, fresh draws"),
    ):
        lines.append(f"| {label} | {_num(ch['before'][key])} | {_num(ch['after'][key])} |")
    m = ch["margins"]
    if m:
        rows = (("gain_margin_db", "gain margin (dB)"), ("phase_margin_deg", "phase margin (deg)"))
        for key, label in rows:
            lines.append(f"| {label} | {m['before'][key]:.2f} | {m['after'][key]:.2f} |")
        lines += ["", f"Required on the fitted plant: {m['required']}: met."]
    else:
        lines += ["", f"Margins: the {s['law']} law has no linear model (its sign term): none."]
    lines += [
        "",
        f"![before and after]({figures['step']})",
        "",
        f"![fresh ITAE]({figures['itae']})",
    ]
    if "margins" in figures:
        lines += ["", f"![margins]({figures['margins']})"]
    return lines


def _live_section(s: dict) -> list[str]:
    live = s.get("live")
    if not live:
        return ["## 5. Live, in lockstep", "", "Not run (--no-live)."]
    return [
        "## 5. Live, in lockstep",
        "",
        f"Plant process with `{s['files']['plant']}`, controller with `tuned.yaml`: "
        f"{live['samples']} samples, live ITAE {_num(live['itae_live'])} rad s^2, "
        f"simulated {_num(live['itae_simulated'])} (relative difference "
        f"{live['relative_difference']:.2g}, allowed {live['tolerance']:g}).",
    ]


def markdown(summary: dict, figures: dict[str, str]) -> str:
    """COMMISSION.md from ``summary`` (what commission.json holds)."""
    s, t = summary, summary["tune"]
    head = [
        f"# Commissioning of {s['recording']}",
        "",
        f"Law {s['law']} ({s['candidate']} of scenario {s['scenario']}), model units "
        f"{s['model_units']}; {t['method']} over {t['candidates']} candidates, seed "
        f"{t['seed']}; written by `theodolite-commission`.",
    ]
    parts = [
        head,
        _fit_section(s, figures),
        _spread_section(s, figures),
        _tune_section(s),
        _check_section(s, figures),
        _live_section(s),
    ]
    return "\n\n".join("\n".join(p) for p in parts) + "\n"


def write_json(summary: dict, out: Path) -> None:
    with replacing(out) as tmp:
        tmp.write_text(json.dumps(finite_json(summary), indent=2), encoding="utf-8")
