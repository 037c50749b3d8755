"""Bode plots of measured frequency responses (pso_tuner.frequency_response) beside the
analysis's prediction: a column per response (P, L, S, T), magnitude, phase and
coherence; and the loop gain of several measurements on one axis (amplitude studies)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

TITLES = {
    "P": "P: angle / applied voltage (dB rad/V)",
    "L": "L = -C P (loop at the plant input)",
    "S": "S = 1/(1+L)",
    "T": "T = L/(1+L)",
}
STYLES = {"delay 0": "-", "delay 1": "--", "late share": ":"}


def _save(fig, plt, out: Path) -> None:
    from theodolite_common.outputs import replacing

    fig.tight_layout()
    with replacing(out) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def bode(res: dict, out: Path, title: str) -> None:
    """The measurement of ``res`` (measure_tool.from_bag, predictions filled in)."""
    from theodolite_bag.plot import _plt

    from . import frequency_response as fr

    plt = _plt()
    m = res["measurement"]
    fig, axes = plt.subplots(3, 4, figsize=(16, 9), sharex=True)
    preds = res.get("predictions", {})
    dense = {}
    if preds:
        w = np.geomspace(m.L.w[0] / 1.5, min(m.L.w[-1] * 1.5, math.pi / m.sample_time), 400)
        late = res["late"] if math.isfinite(res["late"]) else 0.0
        shares = {"delay 0": 0.0, "delay 1": 1.0, "late share": late}
        dense = {
            name: fr.prediction(res["plant"], res["controller"], w, late=shares[name])
            for name in preds
        }
    for col, (name, r) in enumerate(m.responses().items()):
        am, ap, ac = axes[:, col]
        shift = None  # the measured phase on the prediction's branch (multiples of 360)
        for label, p in dense.items():
            text = label if label != "late share" else f"{100 * res['late']:.1f} % late"
            am.semilogx(w, 20 * np.log10(np.abs(p[name])), STYLES[label], color="C0", lw=1,
                        label=f"analysis, {text}")  # fmt: skip
            phase = np.degrees(np.unwrap(np.angle(p[name])))
            at = np.interp(np.log(r.w[0]), np.log(w), phase)
            branch = -360.0 * math.floor((at + 270.0) / 360.0)  # from -270 to 90 deg there
            phase += branch
            if shift is None:
                shift = 360.0 * round((at + branch - r.phase[0]) / 360.0)
            ap.semilogx(w, phase, STYLES[label], color="C0", lw=1)
        am.semilogx(r.w, r.db, "o", color="C3", ms=4, label="measured")
        ap.semilogx(r.w, r.phase + (shift or 0.0), "o", color="C3", ms=4)
        ac.semilogx(r.w, r.coherence, "o-", color="C2", ms=3, lw=0.8)
        am.set_title(TITLES[name], fontsize=9)
        am.set_ylabel("magnitude (dB)")
        ap.set_ylabel("phase (deg)")
        ac.set_ylabel("coherence")
        ac.set_ylim(min(0.9, float(r.coherence.min()) - 0.01), 1.005)
        ac.set_xlabel("frequency (rad/s)")
        for ax in (am, ap, ac):
            ax.grid(True, which="both", alpha=0.3)
        if col == 0:
            am.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    _save(fig, plt, out)


def _branch(phase_deg: np.ndarray) -> np.ndarray:
    """The unwrapped phase on the branch where its first value is within -270..90 deg."""
    return phase_deg - 360.0 * math.floor((phase_deg[0] + 270.0) / 360.0)


def loop_gains(results: list[tuple[str, object]], prediction, out: Path, title: str) -> None:
    """L of several measurements (label, Measurement) with one prediction (w, L), and
    each one's coherence; a loop that did not respond at all is named, not drawn."""
    from theodolite_bag.plot import _plt

    plt = _plt()
    fig, (am, ap, ac) = plt.subplots(
        3, 1, figsize=(9, 10), sharex=True, gridspec_kw={"height_ratios": [3, 3, 1.5]}
    )
    if prediction is not None:
        w, L = prediction
        am.semilogx(w, 20 * np.log10(np.abs(L)), "k-", lw=1, label="analysis (linear)")
        ap.semilogx(w, _branch(np.degrees(np.unwrap(np.angle(L)))), "k-", lw=1)
    for i, (label, m) in enumerate(results):
        if not np.abs(m.L.value).max() > 1e-12:
            am.plot([], [], " ", label=f"{label}: no response (held by stiction)")
            continue
        am.semilogx(m.L.w, m.L.db, "o-", color=f"C{i}", ms=4, lw=0.8, label=label)
        ap.semilogx(m.L.w, _branch(m.L.phase), "o-", color=f"C{i}", ms=4, lw=0.8)
        ac.semilogx(m.L.w, m.L.coherence, "o-", color=f"C{i}", ms=3, lw=0.8)
    am.axhline(0.0, color="k", lw=0.5)
    ap.axhline(-180.0, color="k", lw=0.5)
    am.set_ylabel("|L| (dB)")
    ap.set_ylabel("phase of L (deg)")
    ac.set_ylabel("coherence")
    ac.set_ylim(0, 1.02)
    ac.set_xlabel("frequency (rad/s)")
    for ax in (am, ap, ac):
        ax.grid(True, which="both", alpha=0.3)
    am.legend(fontsize=8)
    am.set_title(title, fontsize=10)
    _save(fig, plt, out)
