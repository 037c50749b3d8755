"""PNG plots of recorded episodes: angle and reference, error, voltage, velocity, and
the ESO's disturbance estimate z3 against the true total disturbance.

One figure per episode, or all episodes overlaid on one figure (one colour each).
Angles are shown in degrees (the paper's unit) or radians; the data stay SI.
"""

from __future__ import annotations

import math
from pathlib import Path

from theodolite_common.outputs import check_file, replacing

from .episodes import sample_time

#: the gains the box on a figure names (the rest are in the bag's parameter events)
SHOWN_GAINS = ("b0", "beta1", "beta2", "beta3", "omega_o", "omega_c", "r", "ntsm_k")
ROWS = ("angle", "error", "voltage", "velocity", "disturbance")


def _plt():
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on CI machines
    import matplotlib.pyplot as plt

    return plt


def _with_gaps(ep, h: float) -> dict:
    """The episode's columns with a NaN row wherever samples are missing, so lines
    break across a gap instead of bridging it."""
    import numpy as np

    d = ep.data
    t = d["t"]
    cuts = np.flatnonzero(np.diff(t) > 1.5 * h) + 1
    if not cuts.size:
        return d
    out = {}
    for key, col in d.items():
        col = np.asarray(col, dtype=float)
        fill = (t[cuts - 1] + h) if key == "t" else np.nan
        out[key] = np.insert(col, cuts, fill)
    return out


def _draw(axes, ep, color=None, overlay=False, deg=True, h: float = 0.001):
    """One episode's curves. Overlaid, only the angle carries the episode's name (the
    legend would grow with every curve of every episode otherwise); dashed lines are
    the reference and the true disturbance throughout."""
    d = _with_gaps(ep, h)
    k = 180.0 / math.pi if deg else 1.0
    t = d["t"]

    def label(text):
        return None if overlay else text

    a_angle, a_err, a_u, a_w, a_f = axes
    a_angle.plot(t, d["y"] * k, color=color, label=ep.name if overlay else "angle")
    if "ref" in d:
        a_angle.plot(t, d["ref"] * k, color=color or "k", ls="--", lw=0.8, label=label("reference"))
        a_err.plot(t, (d["ref"] - d["y"]) * k, color=color, label=label("error"))
    if "u_cmd" in d:
        a_u.plot(t, d["u_cmd"], color=color, lw=0.8, label=label("commanded"))
    applied = d.get("true_u_applied", d.get("applied_voltage", d.get("u")))
    if applied is not None and not overlay:
        a_u.plot(t, applied, lw=0.8, ls=":", label="applied")
    a_w.plot(t, d["omega"] * k, color=color, label=label("encoder"))
    if "true_omega" in d and not overlay:
        a_w.plot(t, d["true_omega"] * k, lw=0.8, ls=":", label="true")
    if "z3" in d:
        a_f.plot(t, d["z3"] * k, color=color, label=label("ESO estimate z3"))
    if "f_true" in d:
        a_f.plot(
            t,
            d["f_true"] * k,
            color=color or "k",
            ls="--",
            lw=0.8,
            label=label("true total disturbance"),
        )


def _voltage_limit(ep) -> float | None:
    limit = ep.controller_params.get("voltage_limit")
    if limit is None:
        try:
            from adrc_controller.config import ControllerConfig
        except ImportError:
            return None
        limit = ControllerConfig().voltage_limit
    limit = float(limit)
    return limit if math.isfinite(limit) else None


def _fmt(v) -> str:
    return f"{v:.5g}" if isinstance(v, float) else str(v)


def summary_text(ep, deg: bool = True) -> str:
    """The box on a single-episode figure: law and gains, key metrics, what is missing."""
    from .episodes import episode_metrics

    given = {**ep.controller_params, **((ep.start_marker or {}).get("gains") or {})}
    gains = {k: given[k] for k in SHOWN_GAINS if k in given}
    law = ep.controller_params.get("law")
    lines = []
    if law or gains:
        text = ", ".join(f"{k} {_fmt(v)}" for k, v in gains.items())
        lines.append(f"law {law or '?'}" + (f": {text}" if text else ""))
    try:
        m = episode_metrics(ep)
    except ValueError as err:
        lines.append(f"no metrics: {err}")
    else:
        a, unit = (180.0 / math.pi, "deg") if deg else (1.0, "rad")
        tc = m["convergence_time"]
        lines.append(
            f"ITAE {m['itae'] * a:.4g} {unit}·s², "
            f"convergence {f'{tc:.3g} s' if math.isfinite(tc) else 'none'}, "
            f"overshoot {m['overshoot']:.3g} %, steady error {m['steady_error'] * a:.3g} {unit}"
        )
    lines += [f"warning: {note}" for note in ep.notes]
    return "\n".join(lines)


def plot_episodes(
    episodes, path, overlay: bool = False, deg: bool = True, title: str = ""
) -> list[Path]:
    """Write the PNG(s); returns the files written.

    Per episode, ``path`` gets ``_<index>`` before its suffix when there is more
    than one episode.
    """
    plt = _plt()
    path = Path(path)
    unit = "deg" if deg else "rad"
    labels = (
        f"angle ({unit})",
        f"error ({unit})",
        "voltage (V)",
        f"velocity ({unit}/s)",
        f"disturbance ({unit}/s²)",
    )
    episodes = [ep for ep in episodes if ep.n >= 2]
    if not episodes:
        raise ValueError("no episode with samples to plot")
    groups = [episodes] if overlay else [[ep] for ep in episodes]
    plans = []
    for group in groups:
        out = path
        if not overlay and len(episodes) > 1:
            out = path.with_name(f"{path.stem}_{group[0].index}{path.suffix or '.png'}")
        plans.append((group, check_file(out)))
    written = []
    for group, out in plans:
        fig, axes = plt.subplots(len(ROWS), 1, figsize=(9, 11), sharex=True)
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for i, ep in enumerate(group):
            h = sample_time(ep)
            _draw(axes, ep, colors[i % len(colors)] if overlay else None, overlay, deg, h)
        limit = _voltage_limit(group[0])
        if limit is not None:
            for sign in (1, -1):
                axes[2].axhline(
                    sign * limit, color="r", ls="--", lw=0.7, label="±limit" if sign > 0 else None
                )
        for ax, label in zip(axes, labels, strict=True):
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7, loc="best", ncol=1 + len(group) // 8)
        if overlay:
            axes[-1].text(
                0.01,
                0.92,
                "solid: ESO z3, dashed: true total disturbance",
                transform=axes[-1].transAxes,
                fontsize=7,
                va="top",
            )
            warnings = sum(len(ep.notes) for ep in group)
            if warnings:
                _box(fig, f"warning: {warnings} notes on missing data (see the log)", "r")
        else:
            ep = group[0]
            _box(fig, summary_text(ep, deg), "r" if ep.notes else "k")
        axes[-1].set_xlabel("episode time (s)")
        head = title or path.stem
        if overlay:
            head += f": {len(group)} episodes (dashed: reference)"
        else:
            ep = group[0]
            where = (
                "" if ep.name.startswith("plant episode") else f"plant episode {ep.plant_episode}, "
            )
            head += f": {ep.name} ({where}{ep.n} samples)"
        axes[0].set_title(head, fontsize=10)
        fig.tight_layout(rect=(0, 0, 1, 0.94))  # the top strip holds the box
        with replacing(out) as tmp:
            fig.savefig(tmp, dpi=100, format="png")
        plt.close(fig)
        written.append(out)
    return written


def _box(fig, text: str, color: str) -> None:
    fig.text(
        0.5,
        0.995,
        text,
        fontsize=7.5,
        ha="center",
        va="top",
        color=color,
        bbox={"boxstyle": "round", "fc": "white", "ec": color, "alpha": 0.9},
    )
