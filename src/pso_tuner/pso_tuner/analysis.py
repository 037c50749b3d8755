"""Linear analysis of the loop: margins, crossover, bandwidth, sensitivity peak.

The model is the controller the node runs (adrc_controller.controller_step, in its
order: ESO update with the measurement and the last applied voltage, then the law)
on the linear part of the plant (motor and viscous friction: ``x'' = a x' + b u`` in
model units; no friction, ripple or quantisation), in discrete time with the sample
time T, a zero-order hold and optionally one more sample of computation delay.

Exact for the linear ESO with the PD law (NLSEF with alpha1 = alpha2 = 1). For the
nonlinear ESO and NLSEF it is the small-signal linearisation (fal's linear-region
gains, ``fal(e, a, d) ~ e d^(a-1)`` for ``|e| < d``), labelled as such; NTSM's sign
term has none, and is refused.

The loop is broken at the plant input: ``L = -C P`` with ``C`` the controller from the
measured angle to the voltage (the feedback sign is inside it), so the closed loop is
stable when ``1 + L`` has no zero outside the unit circle. Margins come from ``L``'s
frequency response evaluated in state-space form (python-control), on a dense grid
with each crossing refined by bisection; python-control's ``margin`` on the loop as a
polynomial transfer function is unreliable here (the plant's double pole at z = 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from adrc_controller.config import ControllerConfig
from adrc_controller.eso import small_signal_gains
from theodolite_plant.config import PlantConfig


class NotLinearisable(ValueError):
    """A law with no linear model (NTSM)."""


@dataclass(frozen=True)
class LinearGains:
    """What the linear model acts with (model units), and whether it is exact."""

    b1: float
    b2: float
    b3: float
    kp: float
    kd: float
    b0: float
    exact: bool  # False: the small-signal linearisation of a nonlinear ESO or NLSEF


def linear_gains(cfg: ControllerConfig) -> LinearGains:
    if cfg.law != "nlsef":
        raise NotLinearisable(f"the {cfg.law} law has no linearisation (its sign term)")
    b1, b2, b3 = small_signal_gains(cfg.beta, cfg.delta, cfg.eso)
    kp, kd = cfg.kp_kd
    exact = cfg.eso == "linear" and cfg.alpha1 == 1.0 and cfg.alpha2 == 1.0
    return LinearGains(
        b1,
        b2,
        b3,
        kp * cfg.delta ** (cfg.alpha1 - 1.0),
        kd * cfg.delta ** (cfg.alpha2 - 1.0),
        cfg.b0,
        exact,
    )


def plant_model(plant: PlantConfig, h: float | None = None) -> control.StateSpace:
    """The plant's linear part, voltage to angle (model units): continuous, or its
    zero-order-hold discretisation for sample time ``h``."""
    sys = control.ss([[0.0, 1.0], [0.0, plant.a]], [[0.0], [plant.b]], [[1.0, 0.0]], [[0.0]])
    return sys if h is None else control.c2d(sys, h, "zoh")


def controller_model(g: LinearGains, h: float, with_reference: bool = False):
    """The controller per sample, angle (and optionally the TD's v1, v2) to voltage.

    State: z1, z2, z3 and the voltage applied last (the ESO's input); inputs: y (and
    v1, v2); output: the voltage of this sample. ``controller_step`` line by line.
    """
    Ae = np.array([[1.0 - h * g.b1, h, 0.0], [-h * g.b2, 1.0, h], [-h * g.b3, 0.0, 1.0]])
    By = h * np.array([[g.b1], [g.b2], [g.b3]])
    Bu = np.array([[0.0], [h * g.b0], [0.0]])
    K = np.array([[-g.kp, -g.kd, -1.0]]) / g.b0  # u = (kp(v1-z1) + kd(v2-z2) - z3)/b0
    A = np.block([[Ae, Bu], [K @ Ae, K @ Bu]])
    B = np.vstack([By, K @ By])
    C = np.hstack([K @ Ae, K @ Bu])
    D = K @ By
    if with_reference:
        Bv = np.vstack([np.zeros((3, 2)), [[g.kp / g.b0, g.kd / g.b0]]])
        B = np.hstack([B, Bv])
        D = np.hstack([D, [[g.kp / g.b0, g.kd / g.b0]]])
    return control.ss(A, B, C, D, h)


def _delay(h: float) -> control.StateSpace:
    return control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], h)


def loop_gain(plant: PlantConfig, cfg: ControllerConfig, delay: int = 0) -> control.StateSpace:
    """``L = -C P`` (discrete), with ``delay`` extra samples of computation delay."""
    h = cfg.sample_time
    P = plant_model(plant, h)
    for _ in range(delay):
        P = P * _delay(h)
    return -(controller_model(linear_gains(cfg), h) * P)


def closed_loop_poles(plant: PlantConfig, cfg: ControllerConfig, delay: int = 0) -> np.ndarray:
    """Poles of the discrete closed loop (the zeros of 1 + L)."""
    return control.feedback(loop_gain(plant, cfg, delay), 1).poles()


def continuous_loop_poles(a: float, b: float, g: LinearGains) -> np.ndarray:
    """Poles of the continuous-time loop (linear ESO and PD on x'' = a x' + b u): the
    theory the discrete model tends to as T -> 0."""
    L = np.array([[g.b1], [g.b2], [g.b3]])
    Aeso = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    Beso = np.array([[0.0], [g.b0], [0.0]])
    K = np.array([[-g.kp, -g.kd, -1.0]]) / g.b0
    # states: plant x1, x2; observer z1, z2, z3
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1, 1] = a
    A[1, 2:] = b * K[0]
    A[2:, 2:] = Aeso - L @ np.array([[1.0, 0.0, 0.0]]) + Beso @ K
    A[2:, 0] = L[:, 0]
    return np.linalg.eigvals(A)


@dataclass
class Margins:
    gain_margin: float  # factor the loop gain may grow by (inf: no phase crossover)
    gain_margin_at: float  # rad/s
    lower_gain_margin: float  # factor it may shrink by (0: none; < 1: conditionally stable)
    lower_gain_margin_at: float  # rad/s
    phase_margin: float  # deg (inf: no gain crossover)
    crossover: float  # rad/s, where |L| = 1
    bandwidth: float  # rad/s, where |T| first drops below 1/sqrt(2)
    sensitivity_peak: float  # Ms = max |1/(1+L)|
    stable: bool
    exact: bool

    def rows(self) -> list[tuple[str, str]]:
        gm_db = 20 * math.log10(self.gain_margin) if math.isfinite(self.gain_margin) else math.inf
        ms_db = 20 * math.log10(self.sensitivity_peak)
        gm = f"{self.gain_margin:.4g} ({gm_db:.2f} dB) at {self.gain_margin_at:.4g} rad/s"
        low = "none"
        if self.lower_gain_margin > 0:
            low_db = 20 * math.log10(self.lower_gain_margin)
            at = self.lower_gain_margin_at
            low = f"{self.lower_gain_margin:.4g} ({low_db:.2f} dB) at {at:.4g} rad/s"
        return [
            ("closed loop", "stable" if self.stable else "UNSTABLE"),
            ("gain margin", gm),
            ("lower gain margin", low),
            ("phase margin", f"{self.phase_margin:.2f} deg"),
            ("crossover", f"{self.crossover:.4g} rad/s"),
            ("closed-loop bandwidth", f"{self.bandwidth:.4g} rad/s"),
            ("sensitivity peak Ms", f"{self.sensitivity_peak:.4g} ({ms_db:.2f} dB)"),
            ("model", "exact (linear ESO, PD)" if self.exact else "small-signal linearisation"),
        ]


def _response(L, w):
    """L(e^{jwT}) of the SISO discrete state-space ``L`` at the frequencies ``w``, as
    C (zI - A)^-1 B + D from its matrices: python-control's frequency_response gives
    the same numbers, at a cost per call that the bisections' single points multiply."""
    z = np.exp(1j * np.atleast_1d(np.asarray(w, dtype=float)) * L.dt)
    A, B = np.asarray(L.A), np.asarray(L.B)[:, :1]
    zI_A = z[:, None, None] * np.eye(A.shape[0]) - A
    x = np.linalg.solve(zI_A, np.broadcast_to(B, (z.size, *B.shape)))
    return (np.asarray(L.C)[:1] @ x)[:, 0, 0] + np.asarray(L.D)[0, 0]


def frequency_response(sys, w) -> np.ndarray:
    """The SISO discrete system ``sys`` at the frequencies ``w`` (rad/s), complex."""
    return _response(sys, w)


def _refine(f, lo, hi, steps=60):
    """Bisection on a sign change of ``f`` between ``lo`` and ``hi`` (log frequency)."""
    flo = f(lo)
    for _ in range(steps):
        mid = math.sqrt(lo * hi)
        fm = f(mid)
        if (fm > 0) == (flo > 0):
            lo, flo = mid, fm
        else:
            hi = mid
    return math.sqrt(lo * hi)


def margins(L: control.StateSpace, exact: bool = True, points: int = 20000) -> Margins:
    """Stability margins and loop figures of the discrete loop gain ``L``."""
    h = L.dt
    w = np.geomspace(1e-3, math.pi / h * 0.999, points)
    Lw = _response(L, w)
    mag, ph = np.abs(Lw), np.unwrap(np.angle(Lw))

    def mag_minus_one(x):
        return abs(_response(L, [x])[0]) - 1.0

    # gain crossover: the last |L| = 1 (the one margins are about for a servo)
    cross = np.flatnonzero(np.diff(np.sign(mag - 1.0)) != 0)
    wc, pm = math.nan, math.inf
    if cross.size:
        i = cross[-1]
        wc = _refine(mag_minus_one, w[i], w[i + 1])
        pm = 180.0 + math.degrees(float(np.angle(_response(L, [wc])[0])))
        pm = (pm + 180.0) % 360.0 - 180.0
    # phase crossovers: the phase through -180 deg (mod 360); the smallest margin wins
    gm, wg = math.inf, math.nan  # the nearest crossing above: |L| < 1 there
    gl, wl = 0.0, math.nan  # the nearest below: |L| > 1 there (gain may only shrink to it)
    k = np.floor((ph + math.pi) / (2 * math.pi))
    for i in np.flatnonzero(np.diff(k) != 0):
        target = (k[i + 1] if ph[i + 1] > ph[i] else k[i]) * 2 * math.pi - math.pi

        def phase_minus(x, target=target, ref=ph[i]):
            p = float(np.angle(_response(L, [x])[0]))
            p += 2 * math.pi * round((ref - p) / (2 * math.pi))
            return p - target

        x = _refine(phase_minus, w[i], w[i + 1])
        g = 1.0 / abs(_response(L, [x])[0])
        if g >= 1.0 and g < gm:
            gm, wg = g, x
        elif g < 1.0 and g > gl:
            gl, wl = g, x
    S = 1.0 / (1.0 + Lw)
    T = Lw / (1.0 + Lw)
    below = np.flatnonzero(np.abs(T) < 1 / math.sqrt(2))
    bw = float(w[below[0]]) if below.size else math.inf
    cl = control.feedback(L, 1)  # 1 + L = 0
    stable = bool(np.all(np.abs(cl.poles()) < 1.0))
    return Margins(gm, wg, gl, wl, pm, wc, bw, float(np.abs(S).max()), stable, exact)


def analyse(
    plant: PlantConfig, cfg: ControllerConfig, delay: int = 0, points: int = 20000
) -> Margins:
    return margins(loop_gain(plant, cfg, delay), exact=linear_gains(cfg).exact, points=points)


def step_response(plant: PlantConfig, cfg: ControllerConfig, v: np.ndarray) -> np.ndarray:
    """The linear loop's angle (rad) for the TD profile ``v`` (n x 2: v1, v2 in model
    units, as controller_step forms them each sample), from rest."""
    h = cfg.sample_time
    g = linear_gains(cfg)
    C = controller_model(g, h, with_reference=True)  # inputs y, v1, v2 -> u
    P = plant_model(plant, h)
    n = len(v)
    xc = np.zeros(C.nstates)
    xp = np.zeros(P.nstates)
    y = np.empty(n)
    for k in range(n):
        y[k] = (P.C @ xp)[0]
        inp = np.array([y[k], v[k, 0], v[k, 1]])
        u = (C.C @ xc + C.D @ inp)[0]
        xc = C.A @ xc + C.B @ inp
        xp = P.A @ xp + P.B[:, 0] * u
    return y / plant.model_per_rad


@dataclass(frozen=True)
class MarginRequirement:
    """Minimum margins a tuned loop must keep (0: no requirement), judged on the
    linear(ised) model with ``delay`` samples of computation delay."""

    gain_margin_db: float = 0.0
    phase_margin_deg: float = 0.0
    delay: int = 1

    def __post_init__(self):
        if self.gain_margin_db < 0 or self.phase_margin_deg < 0 or self.delay not in (0, 1):
            raise ValueError(f"margins need gain/phase >= 0 and delay 0 or 1: {self}")

    @property
    def active(self) -> bool:
        return self.gain_margin_db > 0 or self.phase_margin_deg > 0

    def met(self, plant: PlantConfig, cfg: ControllerConfig, points: int = 2000) -> bool:
        """Is the closed loop stable with at least these margins? A coarse grid (each
        crossing is refined anyway): a tuner asks this of every candidate."""
        m = margins(loop_gain(plant, cfg, self.delay), points=points)
        gm_db = 20 * math.log10(m.gain_margin) if math.isfinite(m.gain_margin) else math.inf
        return m.stable and gm_db >= self.gain_margin_db and m.phase_margin >= self.phase_margin_deg
