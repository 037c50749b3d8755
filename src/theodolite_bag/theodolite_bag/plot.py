"""PNG plots of recorded episodes: angle and reference, error, voltage, velocity, and
the ESO's disturbance estimate z3 against the true total disturbance.

One figure per episode, or all episodes overlaid on one figure (one colour each). This
is the one plotting path: ``theodolite-bag plot`` and the tuner's before/after figure
(:func:`plot_bag`) draw the episodes of a bag with it. The data come in SI from
:mod:`.episodes`, which converts the controller's model units with the bag's
parameters; angles are shown in degrees (the paper's unit) or radians.

The voltage panel shows the applied voltage (the plant's, else the commanded) as its
moving average over ``WINDOW`` with the band of its minimum and maximum there: a law
that switches every sample (NTSM) otherwise draws a solid band. So does the
disturbance panel its z3 (the band too) and true total disturbance, which switch with
the law and with the friction's sign at rest.

What a figure shows is also written into the PNG (text chunk ``theodolite:curves``:
per curve its panel, episode, series, sample count, range and a digest of its data),
so two figures can be compared by what they draw (:func:`curves_of`).
"""

from __future__ import annotations

import hashlib
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from theodolite_common.outputs import check_file, replacing

from .episodes import sample_time

#: the gains the box on a figure names (the rest are in the bag's parameter events)
SHOWN_GAINS = ("b0", "beta1", "beta2", "beta3", "omega_o", "omega_c", "r", "ntsm_k")
ROWS = ("angle", "error", "voltage", "velocity", "disturbance")
WINDOW = 0.02  # s: the moving average of the voltage and disturbance panels
CURVES_KEY = "theodolite:curves"


def _plt():
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on CI machines
    import matplotlib.pyplot as plt

    return plt


@dataclass
class Curve:
    """One drawn line: ``panel`` (a name of ``ROWS``), the episode's name, the
    ``series`` (what the line is), its legend label (None: none) and style."""

    panel: str
    episode: str
    series: str
    t: np.ndarray
    y: np.ndarray
    label: str | None = None
    style: dict | None = None
    band: tuple[np.ndarray, np.ndarray] | None = None  # shaded between these

    def digest(self) -> dict:
        """What the curve is, for a comparison of figures by their data."""
        arrays = [self.t, self.y, *(self.band or ())]
        sha = hashlib.sha256()
        for a in arrays:
            sha.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
        finite = self.y[np.isfinite(self.y)]
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (None, None)
        return {
            "panel": self.panel,
            "episode": self.episode,
            "series": self.series,
            "samples": int(np.isfinite(self.y).sum()),
            "min": lo,
            "max": hi,
            "sha256": sha.hexdigest(),
        }


def _with_gaps(d: dict, h: float) -> dict:
    """The episode's columns with a NaN row wherever samples are missing, so lines
    break across a gap instead of bridging it."""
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


def moving_band(y: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centred moving mean, minimum and maximum of ``y`` over ``n`` samples (fewer at
    the ends; NaN where the window holds no finite sample)."""
    y = np.asarray(y, dtype=float)
    n = max(1, min(int(n), len(y)))
    half = n // 2
    padded = np.pad(y, (half, n - 1 - half), constant_values=np.nan)
    windows = np.lib.stride_tricks.sliding_window_view(padded, n)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN window: NaN it is
        return np.nanmean(windows, 1), np.nanmin(windows, 1), np.nanmax(windows, 1)


def _applied(d: dict):
    return d.get("true_u_applied", d.get("applied_voltage", d.get("u")))


def episode_curves(ep, overlay: bool = False, deg: bool = True) -> list[Curve]:
    """The curves of one episode. Overlaid, only the angle carries the episode's name
    (the legend would grow with every curve of every episode otherwise); dashed lines
    are the reference and the true disturbance throughout."""
    h = sample_time(ep)
    d = ep.data
    k = 180.0 / math.pi if deg else 1.0
    name = ep.name
    out = []

    def add(panel, series, y, label, t=None, **style):
        data = _with_gaps({"t": d["t"] if t is None else t, "y": y}, h)
        out.append(Curve(panel, name, series, data["t"], data["y"], label, style))

    def label(text):
        return None if overlay else text

    add("angle", "y", d["y"] * k, name if overlay else "angle")
    if "ref" in d:
        add("angle", "ref", d["ref"] * k, label("reference"), ls="--", lw=0.8, ref=True)
        add("error", "error", (d["ref"] - d["y"]) * k, label("error"))
    out.extend(_voltage_curves(ep, d, h, overlay))
    add("velocity", "omega", d["omega"] * k, label("encoder"))
    if "true_omega" in d and not overlay:
        add("velocity", "true_omega", d["true_omega"] * k, "true", lw=0.8, ls=":")
    n = max(1, round(WINDOW / h))
    if "z3" in d:
        text = label(f"ESO estimate z3, {_ms()} mean and min..max")
        out.append(_smoothed(name, "disturbance", "z3_mean", d["t"], d["z3"] * k, n, h, text))
    if "f_true" in d:
        text = label(f"true total disturbance, {_ms()} mean")
        out.append(
            _smoothed(
                name,
                "disturbance",
                "f_true_mean",
                d["t"],
                d["f_true"] * k,
                n,
                h,
                text,
                {"ls": "--", "lw": 0.8, "ref": True},
                band=False,
            )
        )
    return out


def _ms() -> str:
    return f"{WINDOW * 1e3:g} ms"


def _smoothed(episode, panel, series, t, y, n, h, label, style=None, band=True) -> Curve:
    """``y`` as its moving average over ``n`` samples, with the band of its minimum
    and maximum there: a signal that switches every sample draws as a line."""
    mean, lo, hi = moving_band(y, n)
    data = _with_gaps({"t": t, "m": mean, "lo": lo, "hi": hi}, h)
    spread = (data["lo"], data["hi"]) if band else None
    return Curve(panel, episode, series, data["t"], data["m"], label, style or {}, spread)


def _voltage_curves(ep, d: dict, h: float, overlay: bool) -> list[Curve]:
    """The applied voltage as its moving average and band (the commanded one where the
    bag has no applied voltage); single, the commanded one's average too."""
    n = max(1, round(WINDOW / h))
    out = []
    applied = _applied(d)
    series = [("applied", applied)] if applied is not None else []
    if "u_cmd" in d and (applied is None or not overlay):
        series.append(("commanded", d["u_cmd"]))
    for i, (what, y) in enumerate(series):
        first = i == 0
        text = None if overlay else f"{what}, {_ms()} mean" + (" and min..max" if first else "")
        style = {"lw": 1.0} if first else {"lw": 0.8, "ls": ":"}
        out.append(
            _smoothed(ep.name, "voltage", f"{what}_mean", d["t"], y, n, h, text, style, first)
        )
    return out


def _render(axes, curves: list[Curve], color) -> None:
    panels = dict(zip(ROWS, axes, strict=True))
    for c in curves:
        style = dict(c.style or {})
        ref = style.pop("ref", False)
        col = color or ("k" if ref else None)
        line = panels[c.panel].plot(c.t, c.y, color=col, label=c.label, **style)[0]
        if c.band is not None:
            panels[c.panel].fill_between(c.t, *c.band, color=line.get_color(), alpha=0.25, lw=0)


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


def _labels(deg: bool) -> tuple[str, ...]:
    unit = "deg" if deg else "rad"
    return (
        f"angle ({unit})",
        f"error ({unit})",
        "voltage (V)",
        f"velocity ({unit}/s)",
        f"disturbance ({unit}/s²)",
    )


def plot_episodes(
    episodes, path, overlay: bool = False, deg: bool = True, title: str = ""
) -> list[Path]:
    """Write the PNG(s); returns the files written.

    Per episode, ``path`` gets ``_<index>`` before its suffix when there is more
    than one episode.
    """
    path = Path(path)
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
    return [_figure(group, out, overlay, deg, title or path.stem) for group, out in plans]


def _figure(group, out: Path, overlay: bool, deg: bool, head: str) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(len(ROWS), 1, figsize=(9, 11), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    drawn = []
    for i, ep in enumerate(group):
        curves = episode_curves(ep, overlay, deg)
        _render(axes, curves, colors[i % len(colors)] if overlay else None)
        drawn += curves
    limit = _voltage_limit(group[0])
    if limit is not None:
        for sign in (1, -1):
            axes[2].axhline(
                sign * limit, color="r", ls="--", lw=0.7, label="±limit" if sign > 0 else None
            )
    for ax, label in zip(axes, _labels(deg), strict=True):
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="best", ncol=1 + len(group) // 8)
    if overlay:
        for ax, text in (
            (axes[2], f"applied voltage: {_ms()} mean, shaded min..max"),
            (
                axes[-1],
                f"{_ms()} means: solid ESO z3 (shaded min..max), dashed true total disturbance",
            ),
        ):
            ax.text(0.01, 0.92, text, transform=ax.transAxes, fontsize=7, va="top")
        warnings = sum(len(ep.notes) for ep in group)
        if warnings:
            _box(fig, f"warning: {warnings} notes on missing data (see the log)", "r")
        head += f": {len(group)} episodes (dashed: reference)"
    else:
        ep = group[0]
        _box(fig, summary_text(ep, deg), "r" if ep.notes else "k")
        where = "" if ep.name.startswith("plant episode") else f"plant episode {ep.plant_episode}, "
        head += f": {ep.name} ({where}{ep.n} samples)"
    axes[-1].set_xlabel("episode time (s)")
    axes[0].set_title(head, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.94))  # the top strip holds the box
    meta = {CURVES_KEY: json.dumps([c.digest() for c in drawn], separators=(",", ":"))}
    with replacing(out) as tmp:
        fig.savefig(tmp, dpi=100, format="png", metadata=meta)
    plt.close(fig)
    return out


def curves_of(png) -> list[dict]:
    """What a figure of :func:`plot_episodes` draws, read back from the PNG (empty for
    a PNG of something else)."""
    from PIL import Image

    with Image.open(png) as im:
        text = im.text.get(CURVES_KEY) if hasattr(im, "text") else None
    return json.loads(text) if text else []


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
