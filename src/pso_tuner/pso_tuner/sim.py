"""Batch closed-loop simulator: many plant + controller pairs, the node's loop offline.

Every candidate ``i`` has its own controller gain row ``G[i]`` (from
:meth:`ControllerConfig.gains`) and plant coefficient row ``C[i]`` (from
:meth:`PlantConfig.coeffs`). The kernels call the plant and controller libraries'
own JIT-compiled functions (:func:`plant_sample`, :func:`encoder_reading`,
:func:`controller_step`), so no law exists twice, and they keep the node's order of
operations in sample ``k`` (model.md "Order of operations"):

1. ``y_k``: encoder angle (rad) of the plant state, plus the noise draw ``noise_k``;
2. ``v_k``: the reference (rad) at episode time ``t_k = k*T``;
3. ``u_k = controller_step(S, g, y_k, v_k)`` (limited voltage);
4. ``plant_sample(x, u_k, t_k, c)`` integrates the sample with ``u_k`` held.

Two kernels share that loop body: :func:`_traces_kernel` records every signal, and
:func:`_itae_kernel` (the PSO fast path) only accumulates ITAE. Both run candidates
in parallel (``numba.prange``) with the whole time loop inside each, which measured
fastest on 2 cores (docs/report/SPEED.md); candidates are independent, so results do
not depend on the thread count or scheduling.

Interfaces are SI: rad, rad/s, V, s. The state inside is in model units, as the
libraries keep it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from adrc_controller.config import G_H, G_MPR, ControllerConfig
from adrc_controller.controller import N_STATE, S_UCMD, S_V1, S_Z1, controller_step
from theodolite_plant.config import P_H, P_RAD, PlantConfig
from theodolite_plant.model import encoder_reading, noise_sequence, plant_sample


@njit(cache=True, inline="always")
def _row(a, i):
    """Row ``i`` of ``a``, or its only row when one row is shared by every candidate."""
    return a[i] if a.shape[0] > 1 else a[0]


@njit(cache=True, inline="always")
def _candidate(G, C, R, V, NOISE, X0, S0, i):
    """Candidate ``i``'s gains, plant coefficients, encoder resolution, reference and
    noise rows, and fresh copies of its plant and controller start states."""
    res = R[i] if R.shape[0] > 1 else R[0]
    return (_row(G, i), _row(C, i), res, _row(V, i), _row(NOISE, i), _row(X0, i).copy(),
            _row(S0, i).copy())  # fmt: skip


@njit(cache=True, inline="always")
def _sample(x, S, g, c, res, noise, v, t, held):
    """Sample k of one loop in the node's order: encoder, controller, plant.

    Returns this sample's encoder angle (rad) and the voltage the driver applied;
    ``x`` and ``S`` advance in place. Both kernels run this, so the order of
    operations exists once. With ``held[2]`` set the controller takes the encoder
    angle and reference of the sample before (``held[0]``, ``held[1]``, then this
    sample's): a fixed-step Euler simulation of controller and plant together, where
    the law at t_k acts on observer and TD states advanced from t_(k-1)'s inputs
    (:func:`make_batch`'s ``input_delay``).
    """
    y, _ = encoder_reading(x[0], x[1], noise, res, c)
    yc, vc = y, v
    if held[2] != 0.0:
        yc, vc = held[0], held[1]
        held[0], held[1] = y, v
    u = controller_step(S, g, yc, vc)
    return y, plant_sample(x, u, t, c)


@njit(cache=True, inline="always")
def _held(S, g, delay):
    """The inputs a delayed controller takes at sample 0: the angle its ESO and TD start
    at (rad), so that its first sample leaves them at rest."""
    held = np.empty(3)
    held[0] = S[S_Z1] / g[G_MPR]
    held[1] = S[S_V1] / g[G_MPR]
    held[2] = 1.0 if delay else 0.0
    return held


@njit(cache=True, parallel=True)
def _traces_kernel(
    G, C, R, V, NOISE, X0, S0, delay, n_samples, record_state, Y, VR, UCMD, UA, TH, OM, PR, ST
):
    """Run every candidate for ``n_samples`` samples, recording all signals (SI).

    Per candidate ``i`` (rows of length 1 are shared by all candidates):
    ``G[i]`` gains, ``C[i]`` plant coefficients, ``R[i]`` encoder resolution (rad),
    ``V[i, k]`` reference (rad), ``NOISE[i, k]`` encoder noise (rad), ``X0[i]`` plant
    state, ``S0[i]`` controller state; ``delay``: the controller takes its inputs one
    sample late (:func:`_sample`). Outputs (n x n_samples): ``Y`` encoder angle,
    ``VR`` reference, ``UCMD`` voltage commanded before the limit, ``UA`` voltage the
    driver applied, ``TH``/``OM`` true angle/velocity at the sample instant, ``PR``
    the TD profile v1 (rad) after the sample; ``ST`` (n x n_samples x N_STATE) the
    controller state after the sample (written only if ``record_state``).
    """
    n = Y.shape[0]
    for i in prange(n):
        g, c, res, v, noise, x, S = _candidate(G, C, R, V, NOISE, X0, S0, i)
        held = _held(S, g, delay)
        T = c[P_H]
        to_rad = c[P_RAD]
        ctrl_to_rad = 1.0 / g[G_MPR]
        for k in range(n_samples):
            t = k * T
            TH[i, k] = x[0] * to_rad
            OM[i, k] = x[1] * to_rad
            Y[i, k], UA[i, k] = _sample(x, S, g, c, res, noise[k], v[k], t, held)
            VR[i, k] = v[k]
            UCMD[i, k] = S[S_UCMD]
            PR[i, k] = S[S_V1] * ctrl_to_rad
            if record_state:
                ST[i, k, :] = S


@njit(cache=True, parallel=True)
def _itae_kernel(G, C, R, V, NOISE, X0, S0, delay, n_samples, active, bound, W, used):
    """PSO fast path: ITAE ``W[i] = sum_k t_k |v_k - y_k| T`` (rad s^2) only.

    The loop is the one of :func:`_traces_kernel`; ``y_k`` is the encoder angle at
    sample ``k``, the signal the live tuner scores (metrics.itae on the bag's encoder).
    Candidates with ``active[i] == False`` are skipped (W = inf).

    Early exit, exact: every term of the sum is >= 0, so once the partial sum exceeds
    ``bound[i]`` the full ITAE does too. The episode stops there and ``W[i]`` is that
    partial sum, a lower bound above ``bound[i]`` (pass inf for the full value).
    ``used[i]`` is the number of samples simulated.
    """
    n = W.shape[0]
    for i in prange(n):
        if not active[i]:
            W[i] = math.inf
            used[i] = 0
            continue
        g, c, res, v, noise, x, S = _candidate(G, C, R, V, NOISE, X0, S0, i)
        held = _held(S, g, delay)
        T = c[P_H]
        limit = bound[i]
        acc = 0.0
        k = 0
        while k < n_samples:
            t = k * T
            y, _ = _sample(x, S, g, c, res, noise[k], v[k], t, held)
            acc += t * abs(v[k] - y)
            k += 1
            if acc * T > limit:  # the very product W is formed with: exact, monotone
                break
        used[i] = k
        W[i] = acc * T if math.isfinite(acc) else math.inf


#: The per-sample signals of :class:`Traces`, in the order :func:`_traces_kernel`
#: writes them (its ``Y, VR, UCMD, UA, TH, OM, PR``).
TRACE_FIELDS = ("y", "v", "u_cmd", "u", "theta", "omega", "profile")


@dataclass
class Traces:
    """Signals of a batch of episodes, SI; arrays are (n_candidates, n_samples).

    ``t`` (s) is the episode time of each sample; ``y`` the encoder angle (rad) the
    controller read, ``v`` the reference (rad), ``u_cmd`` the voltage commanded before
    the limit (V), ``u`` the voltage applied during the sample (V), ``theta`` and
    ``omega`` the true angle (rad) and velocity (rad/s) at the sample instant,
    ``profile`` the TD's transient v1 (rad) after the sample; ``state``
    (n x n_samples x N_STATE, model units, in ``STATE_FIELDS`` order) the controller
    state after each sample, if asked for.
    """

    t: np.ndarray
    y: np.ndarray
    v: np.ndarray
    u_cmd: np.ndarray
    u: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    profile: np.ndarray
    state: np.ndarray | None = None
    labels: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return self.y.shape[0]

    def candidate(self, i: int) -> dict[str, np.ndarray]:
        """One candidate's signals as a dict of 1-D arrays (``t`` included)."""
        return {"t": self.t, **{name: getattr(self, name)[i] for name in TRACE_FIELDS}}

    def metrics(self, i: int) -> dict[str, float]:
        """:func:`metrics.episode_metrics` of candidate ``i`` on the true angle (SI)."""
        from theodolite_common.metrics import episode_metrics

        return episode_metrics(
            self.t,
            self.v[i],
            self.theta[i],
            self.u_cmd[i],
            self.omega[i],
            u=self.u[i],
            profile=self.profile[i],
        )


@dataclass
class Batch:
    """The arrays a kernel runs on; build with :func:`make_batch`."""

    G: np.ndarray  # (n or 1) x N_GAINS
    C: np.ndarray  # (n or 1) x N_COEFFS
    R: np.ndarray  # (n or 1) encoder resolution, rad
    V: np.ndarray  # (n or 1) x n_samples reference, rad
    NOISE: np.ndarray  # (n or 1) x n_samples encoder noise, rad
    X0: np.ndarray  # (n or 1) x 2 plant state, model units
    S0: np.ndarray  # (n or 1) x N_STATE controller state, model units
    n: int
    n_samples: int
    sample_time: float
    input_delay: int = 0  # 1: the controller takes its inputs one sample late

    def kernel_inputs(self) -> tuple:
        """What both kernels take first: G, C, R, V, NOISE, X0, S0 and the delay."""
        return self.G, self.C, self.R, self.V, self.NOISE, self.X0, self.S0, bool(self.input_delay)


def _as_rows(a) -> np.ndarray:
    """``a`` as a C-contiguous float64 2-D array (a 1-D input becomes one shared row)."""
    a = np.asarray(a, dtype=np.float64)
    return np.ascontiguousarray(a[None, :] if a.ndim == 1 else a)


def make_batch(
    plants: PlantConfig | Sequence[PlantConfig],
    controllers: ControllerConfig | Sequence[ControllerConfig] | np.ndarray,
    reference: np.ndarray,
    n_samples: int | None = None,
    initial_angle: float = 0.0,
    input_delay: int = 0,
) -> Batch:
    """Pack configurations into kernel arrays.

    ``plants`` and ``controllers`` are one configuration shared by all candidates or
    one per candidate; ``controllers`` may also be a gain matrix (n x N_GAINS).
    ``reference`` (rad) is (n_samples,) shared or (n, n_samples). The episode starts
    at rest at ``initial_angle`` (rad), with the TD and ESO set to it as
    :meth:`Controller.reset` does, and with the encoder noise of
    :func:`theodolite_plant.model.noise_sequence` (one draw per sample, common to all
    candidates of a plant configuration, as :class:`Plant` gives it).

    ``input_delay = 1``: the controller takes the encoder angle and reference one
    sample late, so that the law at t_k acts on observer and TD states advanced by
    Euler from t_(k-1)'s inputs, as a fixed-step (ode1) simulation of the continuous
    controller with the plant has it (a paper reading, R1). No node runs it.
    """
    if input_delay not in (0, 1):
        raise ValueError(f"input_delay must be 0 or 1 sample, not {input_delay!r}")
    plant_list = [plants] if isinstance(plants, PlantConfig) else list(plants)
    if isinstance(controllers, ControllerConfig):
        G = controllers.gains()[None, :]
    elif isinstance(controllers, np.ndarray):
        G = np.atleast_2d(controllers)
    else:
        G = np.stack([cc.gains() for cc in controllers])
    V = _as_rows(reference)
    if n_samples is None:
        n_samples = V.shape[1]
    if V.shape[1] < n_samples:
        raise ValueError(f"reference has {V.shape[1]} samples, episode needs {n_samples}")
    n = max(G.shape[0], len(plant_list), V.shape[0])
    for name, rows in (("gain", G.shape[0]), ("plant", len(plant_list)), ("ref", V.shape[0])):
        if rows not in (1, n):
            raise ValueError(f"{rows} {name} rows do not match {n} candidates")
    T = plant_list[0].sample_time
    for p in plant_list:
        if p.sample_time != T:
            raise ValueError("all plants of a batch need the same sample time")
    if not np.all(G[:, G_H] == T):
        raise ValueError(f"controller sample_time must equal the plant's ({T} s)")
    C = np.stack([p.coeffs() for p in plant_list])
    R = np.array([p.encoder_resolution for p in plant_list])
    NOISE = np.stack([noise_sequence(p, n_samples) for p in plant_list])
    X0 = np.array([[initial_angle * p.model_per_rad, 0.0] for p in plant_list])
    S0 = np.zeros((G.shape[0], N_STATE))
    S0[:, S_V1] = S0[:, S_Z1] = initial_angle * G[:, G_MPR]
    return Batch(
        G=np.ascontiguousarray(G, dtype=np.float64),
        C=np.ascontiguousarray(C),
        R=R,
        V=np.ascontiguousarray(V[:, :n_samples]),
        NOISE=np.ascontiguousarray(NOISE),
        X0=X0,
        S0=S0,
        n=n,
        n_samples=int(n_samples),
        sample_time=T,
        input_delay=int(input_delay),
    )


def run_traces(batch: Batch, record_state: bool = False, labels=()) -> Traces:
    """Simulate ``batch`` and return every signal (:class:`Traces`)."""
    n, N = batch.n, batch.n_samples
    out = {name: np.empty((n, N)) for name in TRACE_FIELDS}
    ST = np.empty((n, N, N_STATE) if record_state else (1, 1, N_STATE))
    _traces_kernel(*batch.kernel_inputs(), N, record_state, *out.values(), ST)
    # k * T exactly as the kernel (and the node's clock) forms it
    t = np.arange(N) * batch.sample_time
    return Traces(t=t, **out, state=ST if record_state else None, labels=tuple(labels))


def run_itae(
    batch: Batch,
    active: np.ndarray | None = None,
    bound: np.ndarray | None = None,
    return_used: bool = False,
):
    """ITAE (rad s^2) of every candidate of ``batch``; inactive ones score inf.

    With ``bound`` (one per candidate), an episode stops as soon as its ITAE is sure
    to exceed its bound, and its entry is then a lower bound greater than the bound
    (see :func:`_itae_kernel`); entries at or below their bound are exact. With
    ``return_used`` also the number of samples simulated per candidate.
    """
    n = batch.n
    active = np.ones(n, dtype=np.bool_) if active is None else active
    bound = np.full(n, np.inf) if bound is None else np.asarray(bound, dtype=np.float64)
    W = np.empty(n)
    used = np.empty(n, dtype=np.int64)
    _itae_kernel(
        *batch.kernel_inputs(),
        batch.n_samples,
        np.ascontiguousarray(active, dtype=np.bool_),
        np.ascontiguousarray(bound),
        W,
        used,
    )
    return (W, used) if return_used else W
