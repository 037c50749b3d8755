"""PNG plots of recorded episodes: angle and reference, error, voltage, velocity, and
the ESO's disturbance estimate z3 against the true total disturbance.

One figure per episode, or all episodes overlaid on one figure (one colour each).
Angles are shown in degrees (the paper's unit) or radians; the data stay SI.
"""

from __future__ import annotations

import math
from pathlib import Path

ROWS = ("angle", "error", "voltage", "velocity", "disturbance")


def _plt():
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on CI machines
    import matplotlib.pyplot as plt

    return plt


def _draw(axes, ep, color=None, overlay=False, deg=True):
    """One episode's curves. Overlaid, only the angle carries the episode's name (the
    legend would grow with every curve of every episode otherwise); dashed lines are
    the reference and the true disturbance throughout."""
    d = ep.data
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
    if "u" in d and not overlay:
        a_u.plot(t, d["u"], lw=0.8, label="limited")
    applied = d.get("true_u_applied", d.get("applied_voltage"))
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
    written = []
    for group in groups:
        fig, axes = plt.subplots(len(ROWS), 1, figsize=(9, 11), sharex=True)
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for i, ep in enumerate(group):
            _draw(axes, ep, colors[i % len(colors)] if overlay else None, overlay, deg)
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
        axes[-1].set_xlabel("episode time (s)")
        head = title or path.stem
        if overlay:
            head += f": {len(group)} episodes (dashed: reference)"
        else:
            ep = group[0]
            head += f": {ep.name} (plant episode {ep.plant_episode}, {ep.n} samples)"
        axes[0].set_title(head, fontsize=10)
        fig.tight_layout()
        out = path
        if not overlay and len(episodes) > 1:
            out = path.with_name(f"{path.stem}_{group[0].index}{path.suffix or '.png'}")
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=100)
        plt.close(fig)
        written.append(out)
    return written
