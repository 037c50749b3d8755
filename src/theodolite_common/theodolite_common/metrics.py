"""Episode metrics exactly as model.md ("Scenarios", "Tuning") defines them.

Inputs are SI arrays over the samples of one episode: time ``t`` (s), reference
``yr`` (rad), output angle ``y`` (rad), voltage (V), velocity (rad/s). Outputs are SI
too, with the unit in each function's docstring (angles in rad; reports convert to
degrees with :func:`in_degrees`). The error is ``e = yr - y``.

The "reference change" that scales the convergence band and the overshoot is the final
reference minus the initial angle, ``yr[-1] - y[0]``: the distance the axis is asked to
travel (a step's jump, or a ramp's span from the angle it starts at).
"""

from __future__ import annotations

import math

import numpy as np

#: Convergence band: a fraction of the reference change (model.md: 2 %).
BAND = 0.02
#: Share of the episode at its end over which the steady error is averaged (10 %).
STEADY_FRACTION = 0.1

#: Unit of every entry of :func:`episode_metrics`, SI.
UNITS = {
    "itae": "rad*s^2",
    "convergence_time": "s",
    "overshoot": "%",
    "steady_error": "rad",
    "max_tracking_error": "rad",
    "max_profile_error": "rad",
    "peak_time": "s",
    "max_control": "V",
    "max_velocity": "rad/s",
    "voltage_chatter": "V/s",
    "velocity_undulation": "rad/s",
}
_ANGLE_KEYS = (
    "steady_error",
    "max_tracking_error",
    "max_profile_error",
    "max_velocity",
    "velocity_undulation",
    "itae",
)


def _arrays(*arrays):
    out = [np.asarray(a, dtype=float) for a in arrays]
    n = out[0].shape
    for a in out[1:]:
        if a.shape != n:
            raise ValueError(f"signals differ in length: {n} vs {a.shape}")
    if out[0].ndim != 1 or out[0].size == 0:
        raise ValueError("metrics take non-empty 1-D signals")
    return out


def sample_time(t) -> float:
    """The (uniform) sample time ``h`` of a time vector (s)."""
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        raise ValueError("need at least two samples to know the sample time")
    return float(t[1] - t[0])


def itae(t, yr, y, h: float | None = None) -> float:
    """ITAE ``W = sum_k t_k |e_k| h`` (rad s^2), the PSO fitness (paper eq. 24).

    ``h`` defaults to the sample time of ``t``.
    """
    t, yr, y = _arrays(t, yr, y)
    h = sample_time(t) if h is None else h
    return float(np.sum(t * np.abs(yr - y)) * h)


def reference_change(yr, y) -> float:
    """Distance the axis is asked to travel: final reference minus initial angle (rad)."""
    yr, y = _arrays(yr, y)
    return float(yr[-1] - y[0])


def convergence_time(t, yr, y, band: float = BAND, change: float | None = None) -> float:
    """First time after which ``|e|`` stays within ``band * |change|`` to the end (s).

    NaN if the last sample is outside the band (never converged in the episode);
    ``t[0]`` if the error never leaves it.
    """
    t, yr, y = _arrays(t, yr, y)
    change = reference_change(yr, y) if change is None else change
    tol = band * abs(change)
    outside = np.flatnonzero(~(np.abs(yr - y) <= tol))  # NaN counts as outside
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    return math.nan if last == t.size - 1 else float(t[last + 1])


def overshoot(yr, y, change: float | None = None) -> float:
    """``(max y - final yr) / change`` in %, in the direction of travel; 0 if none.

    For a negative change "max" is the extreme in the negative direction.
    """
    yr, y = _arrays(yr, y)
    change = reference_change(yr, y) if change is None else change
    if change == 0:
        return 0.0
    past = np.max(math.copysign(1.0, change) * (y - yr[-1]))
    return max(0.0, float(past) / abs(change) * 100.0)


def peak_time(t, y, change: float) -> float:
    """Time of the extreme angle in the direction of travel (s): the overshoot's peak,
    or the end of a response that never overshoots. The first such sample if tied."""
    t, y = _arrays(t, y)
    return float(t[int(np.argmax(math.copysign(1.0, change) * y))])


def steady_error(yr, y, fraction: float = STEADY_FRACTION) -> float:
    """Mean ``|e|`` over the last ``fraction`` of the samples (rad); at least one sample."""
    yr, y = _arrays(yr, y)
    n = max(1, int(math.ceil(fraction * y.size - 1e-9)))
    return float(np.mean(np.abs(yr[-n:] - y[-n:])))


def max_tracking_error(yr, y) -> float:
    """``max |yr - y|`` (rad). For a step this includes the step itself at t = 0."""
    yr, y = _arrays(yr, y)
    return float(np.max(np.abs(yr - y)))


def max_control(u_cmd) -> float:
    """``max |u|`` of the voltage as commanded, before the limit (V)."""
    (u_cmd,) = _arrays(u_cmd)
    return float(np.max(np.abs(u_cmd)))


def max_velocity(omega) -> float:
    """``max |omega|`` of the shaft velocity (rad/s)."""
    (omega,) = _arrays(omega)
    return float(np.max(np.abs(omega)))


#: Window of the moving average that splits a voltage into its slow and fast parts.
CHATTER_WINDOW = 0.02  # s: 21 samples at 1 kHz, so the fast part is above about 50 Hz


def voltage_chatter(t, u, window: float = CHATTER_WINDOW, h: float | None = None) -> float:
    """Total variation rate of the voltage's fast part (V/s).

    The fast part is ``u`` minus its centred moving average over ``window`` (s); the
    figure is ``sum_k |d_k+1 - d_k| / duration`` of that difference ``d``. A sign-
    switching or noise-driven voltage scores its jumps at every sample; a smooth move,
    or the slow ramp an integrating observer makes while the shaft sticks, scores
    (almost) nothing, since a moving average reproduces a straight line exactly. Zero
    for a constant or linear voltage. Samples within half a window of the ends are left
    out (the average is not centred there).
    """
    t, u = _arrays(t, u)
    half = max(1, int(round(window / (sample_time(t) if h is None else h) / 2)))
    n = 2 * half + 1
    if u.size < n + 1:
        raise ValueError(f"need more than {n} samples for a {window} s chatter window")
    c = np.cumsum(np.concatenate(([0.0], u)))
    smooth = (c[n:] - c[:-n]) / n  # centred mean of u[k-half .. k+half]
    fast = u[half:-half] - smooth
    span = t[-half - 1] - t[half]
    return float(np.sum(np.abs(np.diff(fast))) / span)


def velocity_undulation(omega) -> float:
    """How much the velocity undulates (rad/s): its total variation
    ``sum_k |omega_k+1 - omega_k|`` beyond the ``2 max|omega|`` that one rise from rest
    and one stop cost. Zero for a single-hump profile that starts and ends at rest."""
    (omega,) = _arrays(omega)
    tv = float(np.sum(np.abs(np.diff(omega))))
    return max(0.0, tv - 2.0 * float(np.max(np.abs(omega))))


def episode_metrics(
    t, yr, y, u_cmd, omega, u=None, profile=None, h: float | None = None
) -> dict[str, float]:
    """Every metric of one episode (SI, units in :data:`UNITS`).

    ``h`` is the sample time (default: that of ``t``); give it when ``t`` has gaps.

    ``u`` is the voltage applied (default ``u_cmd``), used for the chatter figure, which
    is about what the motor sees. ``profile`` (the TD's v1 in rad), if given, adds
    ``max_profile_error = max |v1 - y|``, the error against the arranged transient.
    """
    u = u_cmd if u is None else u
    out = {
        "itae": itae(t, yr, y, h),
        "convergence_time": convergence_time(t, yr, y),
        "overshoot": overshoot(yr, y),
        "peak_time": peak_time(t, y, reference_change(yr, y)),
        "steady_error": steady_error(yr, y),
        "max_tracking_error": max_tracking_error(yr, y),
        "max_control": max_control(u_cmd),
        "max_velocity": max_velocity(omega),
        "voltage_chatter": voltage_chatter(t, u, h=h),
        "velocity_undulation": velocity_undulation(omega),
    }
    if profile is not None:
        out["max_profile_error"] = max_tracking_error(profile, y)
    return out


def in_degrees(m: dict[str, float]) -> dict[str, float]:
    """A copy of a metrics dict with the angle entries in degrees (ITAE in deg s^2)."""
    out = dict(m)
    for key in _ANGLE_KEYS:
        if key in out:
            out[key] = math.degrees(out[key])
    return out
