"""The theodolite servo plant (paper eqs. 1-7, model.md "Plant"), batch-capable.

State per plant: ``x = (x1, x2)``, angle and velocity in model units (deg, deg/s in
``paper`` units; rad, rad/s in ``si``). One sample of ``sample_time`` is integrated
in ``substeps`` RK4 steps with the voltage held (zero-order hold).

Friction ``stick`` (Karnopp): at w = 0 the shaft stays while |Tdrive| <= fs; a sign
change of w inside a step ends that step at w = 0 (located by regula falsi) and the
stick test runs again for the rest of it, so the plant never chatters around w = 0.
Friction ``slide``: the Stribeck curve with sgn(0) = 0 (np.sign) evaluated at every RK4 stage,
no stick test (eq. 5 taken literally).

The JIT-compiled functions here are the only implementation of the plant: the node
(:class:`Plant`) and the batch simulator call them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .config import (
    P_A,
    P_B,
    P_FS,
    P_H,
    P_J,
    P_KE,
    P_KT,
    P_KV,
    P_RA,
    P_RAD,
    P_STICK,
    P_SUBSTEPS,
    P_U0,
    PlantConfig,
)
from .friction import (
    drive_torque_at_rest,
    load_torque,
    ripple_torque,
    stribeck_magnitude,
)

_MAX_EVENTS = 4  # reversals handled inside one sub-step; more would be numerical noise


@njit(cache=True)
def _accel(x1, x2, u, t, d, c):
    """dx2/dt with friction direction ``d`` (+1/-1 fixed, or 0: sgn of x2 itself)."""
    if d == 0.0:
        tf = stribeck_magnitude(x2, c) * np.sign(x2)
    else:
        tf = stribeck_magnitude(x2, c) * d
    return c[P_A] * x2 + c[P_B] * u - (tf + ripple_torque(x1, c) + load_torque(t, c)) / c[P_J]


@njit(cache=True)
def _rk4(x1, x2, u, t, dt, d, c):
    k1v = _accel(x1, x2, u, t, d, c)
    h2 = 0.5 * dt
    x2a = x2 + h2 * k1v
    k2v = _accel(x1 + h2 * x2, x2a, u, t + h2, d, c)
    x2b = x2 + h2 * k2v
    k3v = _accel(x1 + h2 * x2a, x2b, u, t + h2, d, c)
    x2c = x2 + dt * k3v
    k4v = _accel(x1 + dt * x2b, x2c, u, t + dt, d, c)
    x1n = x1 + dt / 6.0 * (x2 + 2.0 * x2a + 2.0 * x2b + x2c)
    x2n = x2 + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return x1n, x2n


@njit(cache=True)
def _substep_stick(x1, x2, u, t, dt, c):
    remaining = dt
    for _ in range(_MAX_EVENTS):
        if x2 == 0.0:
            td = drive_torque_at_rest(x1, u, t, c)
            if abs(td) <= c[P_FS]:
                return x1, 0.0
            d = np.sign(td)
        else:
            d = np.sign(x2)
        n1, n2 = _rk4(x1, x2, u, t, remaining, d, c)
        if n2 * d >= 0.0:
            return n1, n2
        # w reversed inside the step: end it where w = 0 (regula falsi on the fraction)
        lo, hi, wlo, whi = 0.0, 1.0, x2, n2
        tau, m1 = 1.0, n1
        for _ in range(3):
            tau = lo + (hi - lo) * wlo / (wlo - whi) if wlo != whi else 0.5 * (lo + hi)
            m1, m2 = _rk4(x1, x2, u, t, tau * remaining, d, c)
            if m2 * d > 0.0:
                lo, wlo = tau, m2
            else:
                hi, whi = tau, m2
        x1, x2 = m1, 0.0
        t += tau * remaining
        remaining -= tau * remaining
        if remaining <= 0.0:
            break
    return x1, x2


@njit(cache=True)
def limit_voltage(u, c):
    """What the driver applies for command ``u``: clamped to +-U0; NaN/inf -> 0 V."""
    if not math.isfinite(u):
        if math.isnan(u):
            return 0.0
        return c[P_U0] if u > 0.0 else -c[P_U0]
    return min(max(u, -c[P_U0]), c[P_U0])


@njit(cache=True)
def plant_sample(x, u_cmd, t, c):
    """Advance one plant ``x`` (float64[2], in place) by one sample; return applied V."""
    u = limit_voltage(u_cmd, c)
    n = int(c[P_SUBSTEPS])
    dt = c[P_H] / n
    x1, x2 = x[0], x[1]
    stick = c[P_STICK] != 0.0
    for i in range(n):
        ti = t + i * dt
        if stick:
            x1, x2 = _substep_stick(x1, x2, u, ti, dt, c)
        else:
            x1, x2 = _rk4(x1, x2, u, ti, dt, 0.0, c)
    x[0], x[1] = x1, x2
    return u


@njit(cache=True)
def plant_step_batch(X, U, t, c, applied):
    """Advance every plant of ``X`` (n x 2) by one sample with commands ``U`` (n)."""
    for i in range(X.shape[0]):
        applied[i] = plant_sample(X[i], U[i], t, c)


@njit(cache=True)
def quantize(value, step):
    """Round ``value`` to a multiple of ``step`` (no-op for step 0)."""
    if step <= 0.0:
        return value
    return math.floor(value / step + 0.5) * step


@njit(cache=True)
def encoder_reading(x1, x2, noise, resolution, c):
    """Encoder angle (rad) and velocity (rad/s) for state (x1, x2) in model units.

    ``noise`` (rad) is added before quantisation; the velocity is the true one,
    quantised to resolution / sample_time.
    """
    theta = quantize(x1 * c[P_RAD] + noise, resolution)
    omega = quantize(x2 * c[P_RAD], resolution / c[P_H])
    return theta, omega


@njit(cache=True)
def friction_torque(x1, x2, u, t, c):
    """Friction torque acting at state (x1, x2) with voltage u (static while stuck)."""
    if x2 != 0.0:
        return stribeck_magnitude(x2, c) * np.sign(x2)
    td = drive_torque_at_rest(x1, u, t, c)
    if c[P_STICK] != 0.0 and abs(td) <= c[P_FS]:
        return td
    return c[P_FS] * np.sign(td) if c[P_STICK] != 0.0 else 0.0


TRUTH_FIELDS = (
    "t",
    "theta",
    "omega",
    "u_applied",
    "T_motor",
    "T_viscous",
    "T_friction",
    "T_ripple",
    "T_load",
)


@njit(cache=True)
def truth_sample(x1, x2, u, t, c, out):
    """Ground truth at (x1, x2) with applied voltage ``u``, SI, in TRUTH_FIELDS order."""
    out[0] = t
    out[1] = x1 * c[P_RAD]
    out[2] = x2 * c[P_RAD]
    out[3] = u
    out[4] = c[P_KT] * (u - c[P_KE] * x2) / c[P_RA]
    out[5] = c[P_KV] * x2
    out[6] = friction_torque(x1, x2, u, t, c)
    out[7] = ripple_torque(x1, c)
    out[8] = load_torque(t, c)


def total_disturbance(truth: dict, config: PlantConfig, b0: float) -> np.ndarray:
    """The ESO's target f = a*x2 + (b - b0)*u - (Tf + Tw + Tl)/J, in model units/s^2."""
    x2 = np.asarray(truth["omega"]) * config.model_per_rad
    u = np.asarray(truth["u_applied"])
    torque = np.asarray(truth["T_friction"]) + truth["T_ripple"] + truth["T_load"]
    return config.a * x2 + (config.b - b0) * u - torque / config.J


class Plant:
    """``n`` independent plants with one configuration, stepped one sample at a time.

    Interfaces are SI: angles in rad, velocities in rad/s, voltages in V.
    """

    def __init__(self, config: PlantConfig | None = None, n: int = 1, angle: float = 0.0):
        self.config = config or PlantConfig()
        self.n = n
        self.x = np.zeros((n, 2))
        self._x0 = self.x[0]  # a view, kept so the single-plant path allocates nothing
        self._applied = np.zeros(n)
        self.reconfigure(self.config)
        self.reset(angle)

    def reconfigure(self, config: PlantConfig):
        """Take new parameters; the state carries over (model units may change)."""
        if hasattr(self, "_c") and config.model_units != self.config.model_units:
            self.x *= config.model_per_rad / self.config.model_per_rad
        if config.noise_seed != getattr(self.config, "noise_seed", None) or not hasattr(
            self, "_rng"
        ):
            self._rng = np.random.default_rng(config.noise_seed)
        self.config = config
        self._c = config.coeffs()
        self._resolution = config.encoder_resolution

    def reset(self, angle: float = 0.0):
        """At rest at ``angle`` (rad), time 0, last applied voltage 0."""
        self.x[:, 0] = angle * self.config.model_per_rad
        self.x[:, 1] = 0.0
        self._applied[:] = 0.0
        self.k = 0
        self._rng = np.random.default_rng(self.config.noise_seed)

    @property
    def t(self) -> float:
        return self.k * self.config.sample_time

    def step(self, u) -> np.ndarray:
        """Apply command(s) ``u`` (V) for one sample; return the applied voltages."""
        u = np.broadcast_to(np.asarray(u, dtype=float), (self.n,))
        plant_step_batch(self.x, np.ascontiguousarray(u), self.t, self._c, self._applied)
        self.k += 1
        return self._applied.copy()

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """Encoder angle (rad) and velocity (rad/s) of every plant at this sample.

        All plants of a batch see the same noise draw (common random numbers), and
        one draw per sample, so a batch of one reproduces any other batch's noise.
        """
        noise = self._noise()
        res = self.config.encoder_resolution
        theta, omega = np.empty(self.n), np.empty(self.n)
        for i in range(self.n):
            theta[i], omega[i] = encoder_reading(self.x[i, 0], self.x[i, 1], noise, res, self._c)
        return theta, omega

    def truth(self) -> dict[str, np.ndarray]:
        """Ground truth now, with the voltage applied during the last sample."""
        out = np.empty((self.n, len(TRUTH_FIELDS)))
        for i in range(self.n):
            truth_sample(self.x[i, 0], self.x[i, 1], self._applied[i], self.t, self._c, out[i])
        return {name: out[:, j] for j, name in enumerate(TRUTH_FIELDS)}

    def _noise(self) -> float:
        sd = self.config.encoder_noise
        return self._rng.normal(0.0, sd) if sd else 0.0

    # A batch of one without per-call allocations, for a 1 kHz node loop. The same JIT
    # functions as step/measure/truth, so the numbers are identical to theirs.

    def step_one(self, u: float) -> float:
        """Batch of one: apply command ``u`` (V) for one sample; return the applied V."""
        if self.n != 1:
            raise ValueError(f"step_one needs a batch of one, this one has {self.n}")
        applied = plant_sample(self._x0, u, self.k * self.config.sample_time, self._c)
        self._applied[0] = applied
        self.k += 1
        return applied

    def measure_one(self) -> tuple[float, float]:
        """Batch of one: encoder angle (rad) and velocity (rad/s); one noise draw."""
        return encoder_reading(self._x0[0], self._x0[1], self._noise(), self._resolution, self._c)

    def truth_into(self, out: np.ndarray) -> None:
        """Batch of one: ground truth into ``out`` (float64[len(TRUTH_FIELDS)])."""
        truth_sample(self._x0[0], self._x0[1], self._applied[0], self.t, self._c, out)


def noise_sequence(config: PlantConfig, n_samples: int) -> np.ndarray:
    """The encoder noise (rad) that :class:`Plant` adds at samples 0..n-1 after reset."""
    if not config.encoder_noise:
        return np.zeros(n_samples)
    return np.random.default_rng(config.noise_seed).normal(0.0, config.encoder_noise, n_samples)
