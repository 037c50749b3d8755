"""Figures of the reproduction report (matplotlib, Agg backend, degrees on the axes).

Every function takes SI traces (:class:`sim.Traces`) and writes one PNG; angles are
converted to degrees here, at the edge where people read them.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display; must precede pyplot

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

DEG = 180.0 / math.pi
#: Points per line after envelope decimation (plenty for a 1600 px wide figure) and the
#: resolution; :func:`draft` lowers both for quick smoke runs.
PLOT_POINTS = 3000
DPI = 110


def draft(on: bool = True):
    """Cheap figures (low resolution, few points) for smoke runs, or back to full."""
    global PLOT_POINTS, DPI
    PLOT_POINTS, DPI = (300, 40) if on else (3000, 110)


def envelope(t: np.ndarray, y: np.ndarray, points: int | None = None):
    """Decimate to about ``points`` points keeping each bucket's min and max.

    A chattering voltage sampled at 1 kHz would alias into a false picture under
    plain decimation; min/max per bucket keeps its band visible.
    """
    points = PLOT_POINTS if points is None else points
    n = y.size
    if n <= points:
        return t, y
    per = int(math.ceil(2 * n / points))
    m = n // per
    tb = t[: m * per].reshape(m, per)
    yb = y[: m * per].reshape(m, per)
    lo, hi = yb.min(axis=1), yb.max(axis=1)
    ts = np.repeat(tb[:, 0], 2)
    ys = np.empty(2 * m)
    ys[0::2], ys[1::2] = lo, hi
    return ts, ys


def _finish(fig, path: Path):
    if DPI >= 100:  # tight_layout is half the cost of a figure; drafts do without it
        fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _colors(n: int):
    cmap = plt.get_cmap("viridis" if n > 3 else "tab10")
    return [cmap(i / max(1, n - 1) * 0.9) if n > 3 else cmap(i) for i in range(n)]


def sweep_figure(path: Path, title: str, runs: list[tuple[str, object]], labels):
    """Angle, error, driving voltage and velocity (paper Figs. 4-6, panels a-d).

    ``runs``: (line style name, Traces) pairs, e.g. ("no limit", tr), ("±9 V", tr);
    the first is drawn solid, the next dashed. Candidate ``i`` keeps its colour.
    """
    fig, axes = plt.subplots(2, 2, figsize=(13, 8), sharex=True)
    styles = ["-", "--", ":"]
    colors = _colors(len(labels))
    panels = [
        ("(a) angular position (°)", lambda tr, i: tr.theta[i] * DEG),
        ("(b) tracking error yr − θ (°)", lambda tr, i: (tr.v[i] - tr.theta[i]) * DEG),
        ("(c) driving voltage, applied (V)", lambda tr, i: tr.u[i]),
        ("(d) angular velocity (°/s)", lambda tr, i: tr.omega[i] * DEG),
    ]
    for ax, (name, get) in zip(axes.flat, panels, strict=True):
        for j, (style_name, tr) in enumerate(runs):
            for i, label in enumerate(labels):
                t, y = envelope(tr.t, get(tr, i))
                ax.plot(
                    t, y, styles[j % 3], color=colors[i], lw=1.0, label=f"{label}, {style_name}"
                )
        if name.startswith("(a)"):
            tr = runs[0][1]
            ax.plot(tr.t, tr.v[0] * DEG, color="0.4", lw=0.8, ls=":", label="reference yr")
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7, ncol=2, loc="lower right")
    fig.suptitle(title, fontsize=11)
    _finish(fig, path)


def pso_history_figure(path: Path, panels: dict[str, dict[str, np.ndarray]], ylabel: str):
    """Best ITAE after each PSO iteration (paper Fig. 9): one panel per model unit
    (their scales differ by orders of magnitude), one line per friction model."""
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4.5), squeeze=False)
    for ax, (name, histories) in zip(axes[0], panels.items(), strict=True):
        for label, h in histories.items():
            ax.plot(np.arange(1, h.size + 1), h, lw=1.5, label=label)
        ax.set_xlabel("iteration")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{name}: best W so far (paper Fig. 9)", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    _finish(fig, path)


def compare_figure(path: Path, title: str, tr, zoom: float = 5.0):
    """Conventional ADRC vs NTSM-ADRC (paper Fig. 10): angle and error, voltage."""
    fig, axes = plt.subplots(2, 2, figsize=(13, 8))
    colors = _colors(tr.n)
    k = min(tr.t.size, int(round(zoom / (tr.t[1] - tr.t[0]))) + 1)
    for i, label in enumerate(tr.labels):
        c = colors[i]
        axes[0, 0].plot(tr.t[:k], tr.theta[i, :k] * DEG, color=c, lw=1.2, label=label)
        t, y = envelope(tr.t, np.abs(tr.v[i] - tr.theta[i]) * DEG)
        axes[0, 1].plot(t, np.maximum(y, 1e-7), color=c, lw=0.8, label=label)
        t, y = envelope(tr.t[:k], tr.u[i, :k])
        axes[1, 0].plot(t, y, color=c, lw=0.8, label=label)
        t, y = envelope(tr.t, tr.theta[i] * DEG)
        axes[1, 1].plot(t, y, color=c, lw=0.8, label=label)
    axes[0, 0].plot(tr.t[:k], tr.v[0, :k] * DEG, color="0.4", ls=":", lw=0.8, label="yr")
    target = tr.v[0, -1] * DEG
    axes[1, 1].set_ylim(target * 0.95, target * 1.05)
    axes[1, 1].axhspan(target * 0.98, target * 1.02, color="0.9", label="±2 % band")
    axes[0, 1].set_yscale("log")
    axes[0, 1].set_ylim(1e-6, 1.0)
    titles = [
        f"(a) angular position, first {zoom:g} s (°)",
        "(b) |tracking error| (°), log scale",
        f"(c) applied voltage, first {zoom:g} s (V)",
        "(d) angular position near the target (°)",
    ]
    for ax, name in zip(axes.flat, titles, strict=True):
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=8, loc="lower right")
    fig.suptitle(title, fontsize=11)
    _finish(fig, path)


def long_run_figure(path: Path, panels: dict[str, object], duration: float):
    """|error| over a long episode, one panel per variant (log scale, degrees)."""
    n = len(panels)
    cols = 2 if n > 1 else 1
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(13, 3.8 * rows), squeeze=False)
    for ax, (name, tr) in zip(axes.flat, panels.items(), strict=False):
        colors = _colors(tr.n)
        for i, label in enumerate(tr.labels):
            t, y = envelope(tr.t, np.abs(tr.v[i] - tr.theta[i]) * DEG)
            ax.plot(t, np.maximum(y, 1e-7), color=colors[i], lw=0.8, label=label)
        ax.set_yscale("log")
        ax.set_ylim(1e-6, 1.0)
        ax.set_title(f"{name}: |yr − θ| (°) over {duration:g} s", fontsize=10)
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper right")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    _finish(fig, path)
