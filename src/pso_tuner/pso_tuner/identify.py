"""Plant identification: the parameters of theodolite_plant's model from a recording.

Any recording with the encoder angle and the voltage will do, closed loop or open
loop, from this project's graph or another tool's. The experiment of
:func:`experiment_reference` (steps of both signs, slow ramps through zero velocity, a
constant-speed run) excites every parameter and is what ``theodolite-identify run``
plays, but the fit assumes nothing about it.

The estimate (:func:`fit`) is an equation-error fit of the torque balance (paper eqs.
1-6) over windows in which the shaft slides one way, weighted by a triangle so that
the inertia term needs angles only (:mod:`pso_tuner.torque_balance`): nothing is
differentiated out of quantised or noisy data. The windows come in four lengths
(``window`` samples x 2, 4, 8, 16), each length weighted by its own residual variance:
the angle's noise weighs 4x less in a window twice as long, so long sliding stretches
(slow constant-speed runs, where the Stribeck speed shows) are used whole. For a fixed
Stribeck speed ws the balance is linear in (J, kv, fc, fs, the ripple's two phases, a
constant load); ws is the minimum of the least-squares cost over a log grid, refined
by golden section. The Stribeck term's speed is a local cubic's slope, its noise
undone in the exponential (a corrected score).

What the regression needs of the data, the fit takes from the data:

- the sample grid from the stamps (jittered stamps are rounded to it; a gap is a
  gap, no window spans it);
- the encoder's noise from the angle's roughness around a local cubic; the inertia
  and damping columns are built from the noisy angle, and least squares would bias
  them (errors in variables), so their noise covariance is taken out of the normal
  equations (bias-compensated least squares);
- the voltage's alignment (which sample's voltage is held over which interval) as the
  lag of -1, 0 or +1 sample that fits best: a recorder's convention is not known;
- windows that break the model (a stop inside, a spike) by their residual: beyond 6
  robust sigmas they are left out (2 % at most).

The uncertainty (1 sigma) is a moving-block bootstrap of the recording's time in 1 s
blocks (whole stretches, so the residuals' correlation and the experiment's uneven
content are resampled as they are, windows of every length alike, ws searched again
in every draw), combined with two terms for what the window length itself moves (the
discretisation, the model's small errors): the spread between the four lengths'
estimates that their noise does not explain (DerSimonian-Laird's between-study
variance), and the change when every length is doubled less the part of that change
that is noise (the draws solve the doubled windows on the same stretches, and their
spread of the change is taken out of its square). A parameter the recording does
not excite is reported as such (:attr:`Fit.unidentified`) with the motion that would
excite it: the ripple, J, kv or fc are then left at the given plant's value, the
Stribeck speed at the cost's minimum (stated unreliable, no sigma); the others are
still estimated, and only a recording that hardly moves is refused.

Everything is in the plant's model units (``model_units``), as PlantConfig holds
them, so the result is a parameter set the plant node takes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from adrc_controller.reference import identification_profile
from theodolite_plant.config import PlantConfig

from . import torque_balance as tb
from .stiction import breakaway_torque, shoot_stiction, stuck_drive

#: the parameters the fit estimates, in PlantConfig's names
FITTED = ("J", "kv", "fc", "fs", "omega_s", "ripple_amplitude", "ripple_phase", "load_torque")
BLOCK_S = 1.0  # s: the bootstrap's block, longer than any correlation of the residuals
SLOW_SLIDING_S = 1.0  # s of sliding below 2 ws that ws needs
MIN_WINDOWS = 20


def random_plant(rng: np.random.Generator, base: PlantConfig, spread: float = 0.5) -> dict:
    """Parameters of a plant drawn around ``base``: J, kv, fc, fs, the Stribeck speed
    and the ripple amplitude each uniform within +-``spread`` of it (fs kept at least
    5 % above fc), the ripple phase uniform. For testing the fit against known truth."""

    def f(v):
        return float(v * rng.uniform(1.0 - spread, 1.0 + spread))

    fc = f(base.fc)
    return {
        "J": f(base.J),
        "kv": f(base.kv),
        "fc": fc,
        "fs": max(1.05 * fc, f(base.fs)),
        "omega_s": f(base.omega_s),
        "ripple_amplitude": f(base.ripple_amplitude),
        "ripple_phase": float(rng.uniform(-math.pi, math.pi)),
    }


def experiment_reference(sample_time: float = 0.001, scale: float = 1.0) -> np.ndarray:
    """The identification profile (rad per sample, from 0), ``scale`` x its length: the
    controller's ``identify`` reference mode
    (:func:`adrc_controller.reference.identification_profile`)."""
    return identification_profile(sample_time, scale)


@dataclass
class Recording:
    """What the fit needs, SI: sample times, encoder angle and velocity, the voltage
    applied from each sample to the next. The velocity is not used by the fit (a
    recorder's velocity may be anything from the state to a filtered difference)."""

    t: np.ndarray
    theta: np.ndarray  # rad
    omega: np.ndarray  # rad/s
    u: np.ndarray  # V, held from t[k] to t[k+1]


@dataclass
class Fit:
    values: dict[str, float]
    sigma: dict[str, float]  # 1 sigma (block bootstrap and discretisation, see module doc)
    residual_rms: float  # N*m, of the window-averaged torque balance
    windows: int
    intervals: int
    omega_s_grid: list[tuple[float, float]] = field(default_factory=list)  # (ws, cost)
    unidentified: dict[str, str] = field(default_factory=dict)  # parameter -> why, what to do
    noise: float = 0.0  # the encoder's noise, rad (1 sigma, quantisation included)
    lag: int = 0  # samples the voltage was shifted by to fit best
    draws: int = 0
    # per parameter (bootstrap, window doubling's change, that change's bootstrap spread)
    sigma_parts: dict[str, tuple[float, float, float]] = field(default_factory=dict)

    def config(self, base: PlantConfig) -> PlantConfig:
        values = {k: v for k, v in self.values.items() if k in FITTED}
        values["fs"] = max(values["fs"], values["fc"])
        return base.replace(**values)


def smooth_velocity(theta: np.ndarray, h: float, half: int = 5) -> np.ndarray:
    """Velocity (rad/s) from the encoder angle by a local linear fit over 2*half+1
    samples (for plots; the fit itself needs none)."""
    return tb.local_velocity(np.asarray(theta, dtype=float), h, half)


# -- the fit -------------------------------------------------------------------------


def _values(p: np.ndarray, ws: float, base: PlantConfig) -> dict[str, float]:
    J, D, fc, a1, a2, tl, dfs = (float(v) for v in p)
    kv = D - base.kT * base.ke / base.ra
    ripple = math.hypot(a1, a2) if math.isfinite(a1) else base.ripple_amplitude
    phase = math.atan2(a2, a1) if math.isfinite(a1) else base.ripple_phase
    return {
        "J": J,
        "kv": kv,
        "fc": fc,
        "fs": fc + dfs if math.isfinite(dfs) else float("nan"),
        "omega_s": float(ws),
        "ripple_amplitude": ripple,
        "ripple_phase": phase,
        "load_torque": tl,
    }


def _unexcited(prob: tb.Problem, ws: float, h: float) -> dict[str, str]:
    """The parameters the windows do not excite, each with the motion that would."""
    out = {}
    # interval-seconds below 2 ws in the shortest windows; each interval is in up to
    # two of them (stride M, length 2M)
    speed = prob.win.parts[0].speed
    slow = float(np.sum(speed < 2.0 * ws) * h)
    fast = float(np.sum(speed > 3.0 * ws) * h)
    if slow / 2.0 < SLOW_SLIDING_S:
        out["omega_s"] = (
            f"{slow / 2:.2g} s of sliding below twice the Stribeck speed (needs "
            f"{SLOW_SLIDING_S:g} s): the Stribeck speed is not identifiable from this "
            "recording; add slow ramps through zero velocity"
        )
    elif fast / 2.0 < SLOW_SLIDING_S:
        # a Stribeck curve that spans every speed the shaft slid at is a friction
        # shape the data cannot tell from fc and kv: a minimum there is no estimate
        out["omega_s"] = (
            f"{fast / 2:.2g} s of sliding above three times the Stribeck speed found "
            f"({ws:.3g}, needs {SLOW_SLIDING_S:g} s): the Stribeck speed is not "
            "identifiable from this recording; add slow ramps through zero velocity "
            "and runs at constant speed"
        )
    period = 2.0 * math.pi / max(prob.base.ripple_teeth, 1) * prob.base.model_per_rad
    ends = np.concatenate((prob.win.x_start, prob.win.x_end))
    span = float(np.ptp(ends)) if len(ends) else 0.0
    # the ripple is locked to the angle: sliding back and forth over part of a period
    # cannot tell it from friction and load, however long it goes on
    if prob.base.ripple_teeth == 0 or span < period:
        out["ripple_amplitude"] = (
            f"the axis slides over {span / period:.2g} of a ripple period (needs 1): the "
            "ripple is not identifiable from this recording; add a constant-speed run "
            "over several ripple periods"
        )
    return out


def _solve_all(prob: tb.Problem, lo: float, hi: float):
    ws, _, grid, costs = prob.search_ws(lo, hi)
    prob.calibrate(ws)
    dropped = prob.trim(ws)
    ws, _, grid, costs = prob.search_ws(lo, hi)
    p, sse = prob.solve(ws)
    return ws, p, sse, grid, costs, dropped


def _pick_lag(g: tb.Grid, base: PlantConfig, window: int, noise: float, lo: float, hi: float):
    """The voltage lag (-1, 0, +1 samples) whose windows the balance fits best."""
    best = None
    for lag in (0, 1, -1):
        prob = tb.Problem(g, base, window, noise, lag, scales=1)
        if len(prob.win) < MIN_WINDOWS:
            continue
        ws, _, _, _ = prob.search_ws(lo, hi, grid=9, steps=8)
        rms = math.sqrt(prob.solve(ws)[1] / len(prob.win))
        if best is None or rms < best[0]:
            best = (rms, lag)
    return 0 if best is None else best[1]


def fit(
    rec: Recording,
    base: PlantConfig,
    window: int = 20,
    ws_range: tuple[float, float] | None = None,
    bootstrap: int = 100,
    seed: int = 0,
) -> Fit:
    """Fit :data:`FITTED` to ``rec`` with the motor constants and model units of
    ``base`` (its other parameters stand in for what the recording does not excite)."""
    if window < 2:
        raise ValueError(f"window must be at least 2 samples, not {window}")
    g = tb.grid_of(rec.t, rec.theta, rec.u, base)
    quantum = base.encoder_resolution * base.model_per_rad
    noise = tb.encoder_noise(g.x, quantum)
    speed_hi = float(np.nanmax(np.abs(np.diff(g.x)))) / g.h if len(g.x) > 1 else 0.0
    probe = tb.Problem(g, base, window, noise, 0, scales=1)
    if len(probe.win) < MIN_WINDOWS:
        raise ValueError(
            f"only {len(probe.win)} windows of {2 * window} sliding samples: the recording "
            "does not move the axis enough (run the identification experiment)"
        )
    lo, hi = ws_range or (max(probe.threshold, 1e-9), max(speed_hi, 10 * probe.threshold))
    lag = _pick_lag(g, base, window, noise, lo, hi)
    prob = tb.Problem(g, base, window, noise, lag)
    ws, p, sse, grid, costs, _ = _solve_all(prob, lo, hi)
    unidentified = _unexcited(prob, ws, g.h)
    if unidentified:
        full = _values(p, ws, base)  # the whole model, ripple included however unsure
        prob.drop = tuple(tb.COLUMNS.index(c) for c in _columns_of(unidentified))
        ws, p, sse, grid, costs, _ = _solve_all(prob, lo, hi)
        # the ripple left out is a torque the balance no longer has: how far the
        # others move when it is put back is part of their uncertainty
        if prob.drop:
            prob.structural = {k: v - _values(p, ws, base)[k] for k, v in full.items()}
    values = _values(p, ws, base)
    if "omega_s" in unidentified:
        # below one count per sample a breakaway cannot show the Stribeck speed; a
        # noisy encoder's angle is constant only by chance, and never a stop
        shot = None
        if noise < 0.5 * quantum:
            shot = _from_breakaways(rec, base, values, (max(lo, quantum / g.h), hi))
        if shot is not None:
            unidentified.pop("omega_s")
            values, sse = _with_breakaways(prob, base, *shot)
        else:
            held = stuck_drive(prob.x, prob.u, prob.w, prob.threshold, base, values)
            if held is not None and held[0] > values["fc"]:
                # without slow sliding the bump's height is an extrapolation; the stops
                # bound it from below, as tightly as the drive rose before each breakaway
                prob.fs_held = held
                values["fs"] = held[0]
    _stand_in(values, unidentified, base)
    sigma = _uncertainty(
        prob, g, base, window, noise, lag, (lo, hi), values, bootstrap, seed, unidentified
    )
    parts = sigma.pop("_parts")
    _unpinned(values, sigma, unidentified, base)
    return Fit(
        values=values,
        sigma=sigma,
        residual_rms=math.sqrt(sse / len(prob.win)) / (window * g.h),
        windows=len(prob.win),
        intervals=int(sum(2 * w.M * len(w) for w in prob.win.parts)),
        omega_s_grid=[(float(a), float(b)) for a, b in zip(grid, costs, strict=True)],
        unidentified=unidentified,
        noise=noise / base.model_per_rad,
        lag=lag,
        draws=bootstrap,
        sigma_parts=parts,
    )


def _columns_of(unidentified: dict) -> list[str]:
    """The regression columns that carry the parameters the data do not excite."""
    # the Stribeck column stays without slow sliding: a friction the balance left out
    # would bias kv and fc; its ws is then the cost's minimum, stated as unreliable
    cols = {"ripple_amplitude": ["a1", "a2"]}
    return [c for key in unidentified for c in cols.get(key, [])]


def _with_breakaways(prob: tb.Problem, base: PlantConfig, fs: float, ws: float):
    """The breakaways show what slow sliding did not: solve again with the Stribeck
    column at their ws, and take their fs. Returns (values, SSE)."""
    prob.drop = tuple(i for i in prob.drop if i != tb.COLUMNS.index("dfs"))
    p, sse = prob.solve(ws)
    values = _values(p, ws, base)
    values["fs"], prob.fs_sliding = fs, values["fs"]
    prob.fixed_ws = ws
    return values, sse


def _from_breakaways(rec: Recording, base: PlantConfig, values: dict, ws_range):
    """(fs, ws) by multiple shooting over the breakaways, or None (no clean stops)."""
    try:
        fitted = base.replace(
            **{k: v for k, v in values.items() if k in FITTED and k not in ("fs", "omega_s")},
            fs=max(values["fc"], 0.0),
        )
    except ValueError:
        return None
    fs_max, _ = breakaway_torque(rec, base, values)
    fs_hi = 1.5 * (fs_max if fs_max is not None else 1.5 * values["fc"])
    return shoot_stiction(rec, fitted, max(fs_hi, 1.01 * values["fc"]), ws_range)


def _spread(xs) -> float:
    x = np.asarray(xs, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.std(x)) if len(x) > 1 else float("nan")


def _unpinned(values: dict, sigma: dict, unidentified: dict, base: PlantConfig) -> None:
    """J, kv, fc that the data do not pin down (outside the physical range, or a
    spread over half their size) are reported so and left at the given plant's."""
    for key in ("J", "kv", "fc"):
        v, s = values[key], sigma[key]
        if key in unidentified or (v > 0 and not s > 0.5 * v) or (key == "kv" and v == 0):
            continue
        unidentified[key] = (
            f"the recording does not pin it down ({v:.4g} +- {s:.2g}): {key} is not "
            "identifiable from this recording; add motion over a range of speeds and "
            "over several ripple periods"
        )
        values[key], sigma[key] = float(getattr(base, key)), float("nan")
    values["fs"] = max(values["fs"], values["fc"])


def _stand_in(values: dict, unidentified: dict, base: PlantConfig) -> None:
    """The given plant's ripple where the recording does not show it."""
    if "ripple_amplitude" in unidentified:
        values["ripple_amplitude"] = base.ripple_amplitude
        values["ripple_phase"] = base.ripple_phase


def _block_counts(start: np.ndarray, chosen: np.ndarray, block: int) -> np.ndarray:
    """How many of the ``chosen`` blocks (first samples, sorted) hold each window's
    first sample."""
    hi = np.searchsorted(chosen, start, side="right")
    return (hi - np.searchsorted(chosen, start - block, side="right")).astype(float)


def _bootstrap(prob, long, base, h, ws_range, values, draws, seed):
    """The estimate of every draw, and (where the doubled window has windows enough)
    the doubled window's estimate of the same stretches of the recording. A draw is
    a moving-block resample of the recording's time: blocks of BLOCK_S starting
    anywhere, as many as cover it, each window counted once per block holding its
    first sample (windows of every length alike)."""
    block = max(1, int(round(BLOCK_S / h)))
    lo, hi = int(prob.win.start.min()), int(prob.win.start.max())
    n_blocks = max(1, int(math.ceil((hi - lo + 1) / block)))
    rng = np.random.default_rng(seed)
    # ws near the full data's: a bracket of a factor 4 each way, within the range
    near = (max(ws_range[0], values["omega_s"] / 4), min(ws_range[1], values["omega_s"] * 4))
    samples, doubled, lengths = [], [], []
    for _ in range(draws):
        chosen = np.sort(rng.integers(lo, max(hi - block + 1, lo) + 1, n_blocks))
        counts = _block_counts(prob.win.start, chosen, block)
        ws, _, _, _ = prob.search_ws(*near, weights=counts, grid=5, steps=14)
        samples.append(_values(prob.solve(ws, counts)[0], ws, base))
        lengths.append(
            [_values(prob.solve(ws, counts, [k])[0], ws, base) for k in range(len(prob.win.parts))]
        )
        if long is not None:
            c2 = _block_counts(long.win.start, chosen, block)
            wl, _, _, _ = long.search_ws(*near, weights=c2, grid=5, steps=14)
            doubled.append(_values(long.solve(wl, c2)[0], wl, base))
    return samples, doubled, lengths


def _between_lengths(prob, values, lengths, base, keys) -> dict[str, float]:
    """Per parameter, the spread between the estimates of each window length alone
    that their noise does not explain (DerSimonian-Laird's between-study variance, the
    lengths taken as studies, each one's sigma from the bootstrap draws): what the
    window length itself moves (discretisation, the model's small errors)."""
    K = len(prob.win.parts)
    if K < 2 or not lengths:
        return {}
    ws = values["omega_s"]
    alone = [_values(prob.solve(ws, None, [k])[0], ws, base) for k in range(K)]
    out = {}
    for key in keys:
        e = np.array([a[key] for a in alone])
        s = np.array([_spread([d[k][key] for d in lengths]) for k in range(K)])
        ok = np.isfinite(e) & np.isfinite(s) & (s > 0)
        if ok.sum() < 2:
            continue
        w = 1.0 / s[ok] ** 2
        mean = float(w @ e[ok] / w.sum())
        q = float(w @ (e[ok] - mean) ** 2)
        out[key] = math.sqrt(max(0.0, (q - (ok.sum() - 1)) / (w.sum() - (w @ w) / w.sum())))
    return out


def _uncertainty(prob, g, base, window, noise, lag, ws_range, values, draws, seed, unidentified):
    """1 sigma: a moving-block bootstrap over 1 s blocks of windows, ws searched again
    in each draw; combined with the change when the window is doubled, less the part
    of that change the bootstrap shows to be noise."""
    keys = [k for k in FITTED if k != "ripple_phase"]
    long = tb.Problem(g, base, 2 * window, noise, lag)
    long.drop, long.fixed_ws = prob.drop, prob.fixed_ws
    other = None
    if long.count >= MIN_WINDOWS:
        # discretisation and model error: what a window twice as long changes
        ws2, p2, *_ = _solve_all(long, *ws_range)  # trimmed before the draws take it
        other = _values(p2, ws2, base)
    else:
        long = None
    samples, doubled, lengths = _bootstrap(prob, long, base, g.h, ws_range, values, draws, seed)
    sigma = {k: _spread([s[k] for s in samples]) for k in keys}
    tau = _between_lengths(prob, values, lengths, base, keys)
    for k, v in tau.items():
        if k != "omega_s":
            sigma[k] = math.hypot(sigma[k], v)
    ph = np.array([s["ripple_phase"] for s in samples])
    sigma["ripple_phase"] = float(np.std(np.angle(np.exp(1j * (ph - values["ripple_phase"])))))
    parts = {}
    if other is not None:
        for k in keys:
            if math.isfinite(other[k]) and math.isfinite(values[k]):
                d = other[k] - values[k]
                noise_d = _spread([b[k] - s[k] for s, b in zip(samples, doubled, strict=True)])
                parts[k] = (sigma[k], d, noise_d)
                # the change holds the noise of both estimates (the bootstrap's spread
                # of it); only what stands above that is the window's bias
                bias2 = d * d - (noise_d * noise_d if math.isfinite(noise_d) else 0.0)
                sigma[k] = math.hypot(sigma[k], math.sqrt(max(bias2, 0.0)))
    for k, d in prob.structural.items():
        if k in keys and k not in ("ripple_amplitude", "omega_s") and math.isfinite(d):
            sigma[k] = math.hypot(sigma[k], d)
    sigma["_parts"] = parts
    if prob.fixed_ws is not None:
        # fs from the breakaways: its distance from the sliding fit's is the spread
        # the two ways of seeing it leave; ws from the breakaways has none to state
        sigma["fs"] = math.hypot(sigma["fs"], values["fs"] - prob.fs_sliding)
        sigma["omega_s"] = float("nan")
    if prob.fs_held is not None:
        # a bound, tight to within the drive's step at a breakaway, and 2 % for the
        # slowest sliding taken for a stop (+1.4..+2.7 % seen on the corpus of seed 2026)
        sigma["fs"] = math.hypot(prob.fs_held[1], 0.02 * prob.fs_held[0])
    # a stand-in, or a minimum the data hardly see, is no estimate: no spread to state
    if "omega_s" in unidentified:
        sigma["omega_s"] = float("nan")
    if tb.COLUMNS.index("a1") in prob.drop:
        sigma["ripple_amplitude"] = sigma["ripple_phase"] = float("nan")
    return sigma
