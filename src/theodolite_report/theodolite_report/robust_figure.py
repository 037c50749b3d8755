"""The robust page's figure: per-variation ITAE of the gain sets, robust against
nominal per variation, and their steps on the nominal gains' worst variation."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pso_tuner import sim
from theodolite_common.outputs import replacing
from theodolite_common.units import DEG_PER_RAD

from .robust_runs import (
    COLORS,
    KEYS,
)
from .robust_sections import (
    itae,
)

# ---------------------------------------------------------------- the figure


def figure(data: dict, traces: sim.Traces, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gs = data["gain_sets"]
    fig, ax = plt.subplots(2, 2, figsize=(12, 9))
    _sorted_panel(ax[0, 0], gs, data["check_variations"])
    _scatter_panel(ax[0, 1], gs, data["worst_variation"]["index"])
    _step_panels(ax[1, 0], ax[1, 1], traces, data)
    title = f"{data['scenario']}: nominal vs robust tuning, checked on fresh plant variations"
    fig.suptitle(title + ("  [QUICK MODE]" if data["quick"] else ""))
    fig.tight_layout()
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def _plain_log(axis) -> None:
    """Log-axis ticks as plain numbers at 1, 2, 5 per decade: matplotlib's default
    labels every minor tick as 3x10^-2 on a short axis, and they overlap."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
    axis.set_minor_formatter(NullFormatter())


def _sorted_panel(ax, gs: dict, n: int) -> None:
    for key in KEYS:
        d = np.sort(gs[key]["fresh_scores"])
        ax.plot(
            np.arange(1, d.size + 1),
            d,
            "o-",
            ms=3,
            color=COLORS[key],
            label=f"{gs[key]['label']}: worst {itae(d[-1])}",
        )
    ax.set_yscale("log")
    _plain_log(ax.yaxis)
    ax.set_xlabel(f"fresh variation, sorted by the gain set's ITAE (of {n})")
    ax.set_ylabel("ITAE (deg·s²)")
    ax.set_title("ITAE on each fresh variation")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)


def _scatter_panel(ax, gs: dict, worst: int) -> None:
    x, y = np.array(gs["nominal"]["fresh_scores"]), np.array(gs["robust"]["fresh_scores"])
    ax.scatter(x, y, s=18, color="k", alpha=0.7, label="a fresh variation")
    ax.scatter(
        x[worst],
        y[worst],
        s=90,
        facecolors="none",
        edgecolors=COLORS["nominal"],
        lw=2,
        label="the nominal gains' worst",
    )
    lo, hi = min(x.min(), y.min()) / 1.2, max(x.max(), y.max()) * 1.2
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="equal ITAE")
    ax.text(
        0.97,
        0.04,
        f"robust lower on {int(np.sum(y < x))} of {x.size}",
        transform=ax.transAxes,
        ha="right",
        fontsize=9,
    )
    ax.set_xscale("log")
    ax.set_yscale("log")
    _plain_log(ax.xaxis)
    _plain_log(ax.yaxis)
    ax.set_xlim(lo, hi)
    ax.set_ylim(lo, hi)
    ax.set_aspect("equal")
    ax.set_xlabel("ITAE, nominal gains (deg·s²)")
    ax.set_ylabel("ITAE, robust gains (deg·s²)")
    ax.set_title("Robust against nominal gains, per fresh variation")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")


#: deg: the error panel's floor; the error's zero crossings would dive to 1e-9
ERROR_FLOOR = 1e-4


def _step_panels(ax_a, ax_e, tr: sim.Traces, data: dict) -> None:
    w = data["worst_variation"]
    ax_a.plot(tr.t, tr.v[0] * DEG_PER_RAD, "k:", lw=1, label="reference")
    for i, key in enumerate(KEYS):
        score = itae(data["gain_sets"][key]["fresh_scores"][w["index"]])
        label = f"{tr.labels[i]}: ITAE {score}"
        ax_a.plot(tr.t, tr.theta[i] * DEG_PER_RAD, color=COLORS[key], label=label)
        # the true angle's error: the encoder's (the ITAE's) adds its noise, a fuzz of
        # up to an arcsec that would hide the steady errors told apart here
        err = np.abs(tr.v[i] - tr.theta[i]) * DEG_PER_RAD
        ax_e.plot(tr.t, np.maximum(err, ERROR_FLOOR), color=COLORS[key], lw=1, label=label)
    step_at = w["plant"].get("load_step_time")
    for ax in (ax_a, ax_e):
        if step_at:  # the variation's load step: where a settled error moves again
            torque = w["plant"].get("load_step_torque", 0.0)
            ax.axvline(step_at, color="g", lw=0.8, ls="--", label=f"load step {torque:+.3f} N·m")
        ax.set_xlabel("time (s)")
        ax.grid(True, which="both", alpha=0.3)
    ax_a.set_ylabel("angle θ (°)")
    ax_a.set_title(f"Step on fresh variation #{w['index']} (the nominal gains' worst)")
    ax_a.legend(fontsize=8, loc="lower right")
    ax_e.set_yscale("log")
    ax_e.set_ylim(bottom=ERROR_FLOOR)
    ax_e.set_ylabel("tracking error |yr − θ| (°)")
    ax_e.set_title(f"Tracking error on fresh variation #{w['index']}")
    ax_e.legend(fontsize=8, loc="lower left")
