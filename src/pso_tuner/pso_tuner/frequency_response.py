"""The loop's frequency response from a recording with a periodic excitation, and the
analysis's prediction of it.

The excitation ``d`` is added to the controller's output before the limit
(adrc_controller.excitation), so with ``u_fb`` the law's own output, ``u = u_fb + d``
the voltage sent, ``u_a`` the voltage the plant applied (``u`` where there is no
record of it) and ``y`` the angle:

* ``S = G_u,d``: the sensitivity at the plant input, ``1/(1 + L)``;
* ``T = -G_ufb,d``: the complementary sensitivity, ``L/(1 + L)``;
* ``L = -G_ufb,d / G_u,d``: the open loop broken at the plant input (``-C P``);
* ``P = G_y,d / G_ua,d``: the plant, angle over applied voltage. Not ``y/u``, which the
  feedback biases towards ``-1/C`` wherever a disturbance drives the loop.

Each ``G_x,d`` is the H1 estimate over whole periods of the excitation, each period's
DFT taken at the excited bins: ``G = sum X_m D_m* / sum |D_m|^2``, with its coherence
``|sum X_m D_m*|^2 / (sum |X_m|^2 sum |D_m|^2)`` (1 for a linear noise-free loop; what
noise, friction or quantisation add in a period that is not the excitation's response
lowers it). A ratio's coherence is the smaller of its two. The first ``skip`` samples
(the transient) are left out, and whole periods from there on averaged, at least two: in
the periodic steady state a period may start anywhere (a shift turns each spectrum by
the same phase, which the ratios cancel). A ramp in the angle (a measurement on a
moving reference, where friction acts as a constant) is taken out first.

Margins are read from the measured L at its lines: crossings of ``|L| = 1`` and of the
phase through -180 deg, interpolated by cubic splines of log|L| and the unwrapped phase
over log frequency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class MeasurementError(ValueError):
    """A recording that gives no estimate (too short, no excitation)."""


@dataclass(frozen=True)
class Response:
    """One frequency response at the excited lines."""

    w: np.ndarray  # rad/s
    value: np.ndarray  # complex
    coherence: np.ndarray

    @property
    def db(self) -> np.ndarray:
        return 20 * np.log10(np.maximum(np.abs(self.value), 1e-300))

    @property
    def phase(self) -> np.ndarray:
        """deg, unwrapped along the lines"""
        return np.degrees(np.unwrap(np.angle(self.value)))


@dataclass(frozen=True)
class Measurement:
    P: Response  # rad/V
    L: Response
    S: Response
    T: Response
    periods: int  # averaged
    period: int  # samples
    sample_time: float

    def responses(self) -> dict[str, Response]:
        return {"P": self.P, "L": self.L, "S": self.S, "T": self.T}


def excited_bins(d_period: np.ndarray, floor: float = 1e-4) -> np.ndarray:
    """The DFT bins of one period of the excitation that carry it (power above
    ``floor`` of the strongest bin's), DC left out."""
    D = np.abs(np.fft.rfft(d_period)) ** 2
    D[0] = 0.0
    return np.flatnonzero(D > floor * D.max())


def find_period(d: np.ndarray, longest: int | None = None) -> int:
    """The period (samples) of a periodic excitation: the first lag after zero at
    which it repeats itself (within 1e-6 of its power)."""
    d = np.asarray(d, dtype=float)
    longest = longest or len(d) // 2
    x = d - d.mean()
    n = 1 << (2 * len(x) - 1).bit_length()
    F = np.fft.rfft(x, n)
    ac = np.fft.irfft(F * np.conj(F), n)[: longest + 1]
    # sum over the overlap of (d[i+p] - d[i])^2, from the autocorrelation and the energies
    c = np.concatenate([[0.0], np.cumsum(x * x)])
    lags = np.arange(1, longest + 1)
    m = len(x) - lags
    diff = c[m] + (c[-1] - c[lags]) - 2 * ac[1:]
    power = c[-1] / len(x)
    ok = np.flatnonzero(diff / np.maximum(m, 1) < 1e-6 * power)
    if not ok.size or power == 0:
        raise MeasurementError("the excitation repeats itself nowhere: not periodic")
    return int(lags[ok[0]])


def _h1(X: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """H1 estimate and coherence per bin, from per-period spectra (periods x bins)."""
    sxd = (X * np.conj(D)).sum(axis=0)
    sdd = (np.abs(D) ** 2).sum(axis=0)
    sxx = (np.abs(X) ** 2).sum(axis=0)
    coh = np.abs(sxd) ** 2 / np.maximum(sdd * sxx, 1e-300)
    return sxd / sdd, np.minimum(coh, 1.0)


def _without_trend(rows: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Periods (rows, their period numbers ``index``) of a signal that is periodic plus
    a ramp (an angle on a moving reference) without the ramp: the periods' means differ
    by the ramp alone, so their slope is the ramp's, exactly; a periodic signal keeps
    its values (slope 0). A ramp left in would leak into every bin."""
    means = rows.mean(axis=1)
    slope = np.polyfit(index, means, 1)[0] / rows.shape[1]
    t = index[:, None] * rows.shape[1] + np.arange(rows.shape[1])[None, :]
    return rows - slope * t


def estimate(
    d,
    y,
    u,
    u_fb,
    period: int,
    sample_time: float,
    u_applied=None,
    skip: int = 0,
    bins: np.ndarray | None = None,
) -> Measurement:
    """P, L, S and T from sample-aligned records (SI), the excitation ``d`` periodic
    with ``period`` samples from the first sample on (see the module docstring)."""
    arrays = [np.asarray(a, dtype=float) for a in (d, y, u, u_fb)]
    arrays.append(arrays[2] if u_applied is None else np.asarray(u_applied, dtype=float))
    n = min(len(a) for a in arrays)
    whole = max((n - skip) // period, 0)
    a, b = skip, skip + whole * period
    seg = [x[a:b].reshape(-1, period) for x in arrays]
    # a period with a sample missing (a realtime loop's skipped sample or outage) is
    # left out whole: what is averaged are whole periods
    keep = np.logical_and.reduce([np.isfinite(x).all(axis=1) for x in seg])
    periods = int(keep.sum())
    if periods < 2:
        raise MeasurementError(
            f"{n} samples hold {whole} periods of {period} samples after the {skip} to "
            f"settle, {periods} of them complete: at least 2 are needed to average"
        )
    seg = [x[keep] for x in seg]
    seg[1] = _without_trend(seg[1], np.flatnonzero(keep))
    spectra = [np.fft.rfft(x, axis=1) for x in seg]
    if bins is None:
        bins = excited_bins(seg[0][0])
    if not len(bins):
        raise MeasurementError("the excitation is zero: nothing was injected")
    D, Y, U, UFB, UA = (s[:, bins] for s in spectra)
    g_yd, c_yd = _h1(Y, D)
    g_ud, c_ud = _h1(U, D)
    g_fd, c_fd = _h1(UFB, D)
    g_ad, c_ad = _h1(UA, D)
    if not (np.all(np.abs(g_ud) > 0) and np.all(np.abs(g_ad) > 0)):
        raise MeasurementError(
            "the voltage carries no excitation at some lines: held at the limit throughout?"
        )
    w = 2 * math.pi * np.asarray(bins) / (period * sample_time)
    return Measurement(
        P=Response(w, g_yd / g_ad, np.minimum(c_yd, c_ad)),
        L=Response(w, -g_fd / g_ud, np.minimum(c_fd, c_ud)),
        S=Response(w, g_ud, c_ud),
        T=Response(w, -g_fd, c_fd),
        periods=periods,
        period=period,
        sample_time=sample_time,
    )


@dataclass(frozen=True)
class MeasuredMargins:
    gain_margin: float  # factor (inf: no phase crossover with |L| < 1 in the band)
    gain_margin_at: float
    lower_gain_margin: float  # factor (0: none in the band)
    lower_gain_margin_at: float
    phase_margin: float  # deg (inf: no gain crossover in the band)
    crossover: float  # rad/s

    def rows(self) -> list[tuple[str, str]]:
        def factor(g, at):
            if not math.isfinite(g) or g <= 0:
                return "none in the band"
            return f"{g:.4g} ({20 * math.log10(g):.2f} dB) at {at:.4g} rad/s"

        pm = (
            "none in the band"
            if not math.isfinite(self.phase_margin)
            else f"{self.phase_margin:.2f} deg"
        )
        return [
            ("gain margin", factor(self.gain_margin, self.gain_margin_at)),
            ("lower gain margin", factor(self.lower_gain_margin, self.lower_gain_margin_at)),
            ("phase margin", pm),
            (
                "crossover",
                f"{self.crossover:.4g} rad/s" if math.isfinite(self.crossover) else "none",
            ),
        ]


def margins(L: Response, fine: int = 4000) -> MeasuredMargins:
    """Margins and crossover of a measured loop gain (see the module docstring)."""
    from scipy.interpolate import CubicSpline

    if not np.abs(L.value).max() > 1e-12:
        # the loop did not respond at all (a shaft held by stiction): no crossing
        return MeasuredMargins(math.inf, math.nan, 0.0, math.nan, math.inf, math.nan)
    x = np.log(L.w)
    # (a loop that did not respond at all, a stuck shaft, has |L| = 0: no crossing)
    mag = CubicSpline(x, np.log(np.maximum(np.abs(L.value), 1e-300)))
    ph = CubicSpline(x, np.unwrap(np.angle(L.value)))
    xs = np.linspace(x[0], x[-1], fine)

    def crossings(f, level):
        v = f(xs) - level
        out = []
        for i in np.flatnonzero(np.diff(np.sign(v)) != 0):
            lo, hi = xs[i], xs[i + 1]
            for _ in range(50):  # bisection on the spline
                mid = 0.5 * (lo + hi)
                if (f(mid) - level > 0) == (v[i] > 0):
                    lo = mid
                else:
                    hi = mid
            out.append(0.5 * (lo + hi))
        return out

    wc, pm = math.nan, math.inf
    gains = crossings(mag, 0.0)
    if gains:
        xc = gains[-1]  # the last |L| = 1, as the analysis takes it
        wc = math.exp(xc)
        pm = (180.0 + math.degrees(float(ph(xc))) + 180.0) % 360.0 - 180.0
    gm, wg, gl, wl = math.inf, math.nan, 0.0, math.nan
    p = ph(xs)
    for k in range(
        int(np.floor(p.min() / (2 * math.pi))) - 1, int(np.ceil(p.max() / (2 * math.pi))) + 1
    ):
        for xp in crossings(ph, (2 * k - 1) * math.pi):
            g = 1.0 / math.exp(float(mag(xp)))
            if g >= 1.0 and g < gm:
                gm, wg = g, math.exp(xp)
            elif g < 1.0 and g > gl:
                gl, wl = g, math.exp(xp)
    return MeasuredMargins(gm, wg, gl, wl, pm, wc)


def gain_at(L: Response, w: float) -> float:
    """|L| (dB) at ``w`` rad/s, interpolated over log frequency between the lines."""
    return float(np.interp(math.log(w), np.log(L.w), L.db))


def transport_phase(measured: Response, predicted: np.ndarray, below: float) -> tuple[float, float]:
    """The measured loop's extra phase lag over the prediction (deg, mean below
    ``below`` rad/s) and the delay (s) that explains it best (least squares of the
    phase difference against -w*tau)."""
    keep = measured.w < below
    dphi = np.angle(measured.value[keep] / predicted[keep])
    w = measured.w[keep]
    tau = float(-(w @ dphi) / (w @ w)) if keep.any() else math.nan
    return float(np.degrees(dphi).mean()) if keep.any() else math.nan, tau


def late_share(u: np.ndarray, u_applied_next: np.ndarray) -> tuple[float, int]:
    """The share of commands that reached the plant a sample late, and how many samples
    could be judged: ``u[k]`` the command answering sample k, ``u_applied_next[k]`` the
    voltage the plant applied from k to k+1 (plant_truth of sample k+1). A sample is
    judged where u[k] and u[k-1] differ (else a slip changes nothing)."""
    u = np.asarray(u, dtype=float)
    ua = np.asarray(u_applied_next, dtype=float)
    cur, prev, got = u[1:], u[:-1], ua[1:]
    judged = np.isfinite(got) & (np.abs(cur - prev) > 1e-12)
    late = judged & (np.abs(got - prev) < np.abs(got - cur))
    n = int(judged.sum())
    return (float(late.sum()) / n if n else math.nan), n


def prediction(plant, cfg, w: np.ndarray, late: float = 0.0) -> dict[str, np.ndarray]:
    """The analysis's P (rad/V), L, S and T at ``w`` (rad/s): delay 0, each command
    reaching the plant a sample late with probability ``late`` (the loop gain's mean,
    ``L0 ((1 - late) + late z^-1)``)."""
    from . import analysis

    h = cfg.sample_time
    L0 = analysis.frequency_response(analysis.loop_gain(plant, cfg, 0), w)
    z1 = np.exp(-1j * w * h)
    L = L0 * ((1.0 - late) + late * z1)
    P = analysis.frequency_response(analysis.plant_model(plant, h), w) / plant.model_per_rad
    return {"P": P, "L": L, "S": 1.0 / (1.0 + L), "T": L / (1.0 + L)}


def deviations(measured: Measurement, predicted: dict, band=(0.0, math.inf)) -> dict:
    """Largest |dB| and |deg| deviation of each measured response from the predicted
    one, and the smallest coherence, over the lines in ``band``."""
    out = {}
    for name, r in measured.responses().items():
        keep = (r.w >= band[0]) & (r.w <= band[1])
        ratio = np.maximum(np.abs(r.value[keep]), 1e-300) / np.abs(predicted[name][keep])
        ratio = ratio * np.exp(1j * np.angle(r.value[keep] / predicted[name][keep]))
        out[name] = (
            float(np.abs(20 * np.log10(np.abs(ratio))).max()),
            float(np.abs(np.degrees(np.angle(ratio))).max()),
            float(r.coherence[keep].min()),
        )
    return out
