"""One controller sample: ESO, TD, law, limit, in the order of model.md ("Order of
operations"). The node and the batch simulator both call :func:`controller_step`;
it is the only place where the blocks are put together.

Interfaces are SI (rad, V); the blocks work in model units, converted here.

An excitation ``d`` (adrc_controller.excitation) is added to the law's output before
the limit; the ESO takes the voltage the controller itself put out (the one sent less
the excitation), so that the excitation enters the loop where a load disturbance does,
and the loop measured at the injection point is the one pso_tuner.analysis breaks at
the plant input (``L = -C P``). With ``d = 0`` this is the plain step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .config import (
    G_A1,
    G_A2,
    G_B0,
    G_B1,
    G_B2,
    G_B3,
    G_DELTA,
    G_ESN,
    G_ETA,
    G_H,
    G_H0,
    G_K,
    G_KD,
    G_KP,
    G_LAW,
    G_LG,
    G_LINEAR,
    G_MPR,
    G_NB,
    G_P,
    G_PHI,
    G_Q,
    G_R,
    G_UMAX,
    ControllerConfig,
)
from .eso import eso_update
from .nlsef import nlsef_law
from .ntsm import ntsm_law
from .td import td_update

#: Layout of the controller state vector (also the state topic's fields).
#: ``u_cmd`` is before the limit (excitation included), ``u`` the voltage sent,
#: ``excitation`` the excitation added in this sample (V).
STATE_FIELDS = ("v1", "v2", "fh", "z1", "z2", "z3", "u0", "s", "u_cmd", "u", "excitation")
(S_V1, S_V2, S_FH, S_Z1, S_Z2, S_Z3, S_U0, S_S, S_UCMD, S_U, S_EXC) = range(len(STATE_FIELDS))
N_STATE = len(STATE_FIELDS)


@njit(cache=True)
def limit(u, umax):
    """Clamp to +-umax; NaN becomes 0 V (a broken law must not drive the motor)."""
    if u != u:
        return 0.0
    return min(max(u, -umax), umax)


@njit(cache=True)
def controller_step(S, g, y, v):
    """One sample for state ``S`` (float64[N_STATE], in place) and gains ``g``.

    ``y``: encoder angle (rad); ``v``: reference (rad). Returns the limited voltage,
    which is also what the ESO takes as the applied input next sample.
    """
    return controller_step_excited(S, g, y, v, 0.0)


@njit(cache=True)
def controller_step_excited(S, g, y, v, d):
    """:func:`controller_step` with the excitation ``d`` (V) added before the limit."""
    k = g[G_MPR]
    h = g[G_H]
    u_own = S[S_U] - S[S_EXC]  # what the controller put out last sample
    z1, z2, z3 = eso_update(S[S_Z1], S[S_Z2], S[S_Z3], y * k, u_own, g[G_B1], g[G_B2],
                            g[G_B3], g[G_DELTA], g[G_B0], h, g[G_LINEAR] != 0.0,
                            int(g[G_ESN]))  # fmt: skip
    v1, v2, fh = td_update(S[S_V1], S[S_V2], v * k, g[G_R], g[G_H0], h)
    if g[G_LAW] == 1.0:
        u, s = ntsm_law(v1, v2, fh, z1, z2, z3, g[G_NB], g[G_P], g[G_Q], g[G_K], g[G_LG],
                        g[G_ETA], g[G_PHI], g[G_B0])  # fmt: skip
        u0 = g[G_B0] * u + z3
    else:
        u, u0 = nlsef_law(v1, v2, z1, z2, z3, g[G_KP], g[G_KD], g[G_A1], g[G_A2], g[G_DELTA],
                          g[G_B0])  # fmt: skip
        s = 0.0
    u += d
    ul = limit(u, g[G_UMAX])
    S[S_V1], S[S_V2], S[S_FH] = v1, v2, fh
    S[S_Z1], S[S_Z2], S[S_Z3] = z1, z2, z3
    S[S_U0], S[S_S], S[S_UCMD], S[S_U], S[S_EXC] = u0, s, u, ul, d
    return ul


@njit(cache=True)
def controller_step_batch(S, G, Y, V, out):
    """Every loop of ``S`` (n x N_STATE) with gains ``G`` (n x N_GAINS) for one sample."""
    for i in range(S.shape[0]):
        out[i] = controller_step(S[i], G[i], Y[i], V[i])


class Controller:
    """``n`` controllers (one by default); gains swap whole, state is kept (bumpless)."""

    def __init__(self, config: ControllerConfig | None = None, n: int = 1):
        self.n = n
        self.S = np.zeros((n, N_STATE))
        self._out = np.zeros(n)
        self.configure(config or ControllerConfig())

    def configure(self, config: ControllerConfig):
        """New gains from the next update on. Observer and TD state carry over."""
        g = config.gains()
        if hasattr(self, "config") and config.model_units != self.config.model_units:
            # the state is in model units: keep the physical estimate when they change
            scale = g[G_MPR] / self.G[0, G_MPR]
            self.S[:, [S_V1, S_V2, S_FH, S_Z1, S_Z2, S_Z3, S_U0]] *= scale
        self.config = config
        self.G = np.tile(g, (self.n, 1))

    def reset(self, angle: float = 0.0):
        """Clear TD and ESO: at rest at ``angle`` (rad), no applied voltage."""
        self.S[:] = 0.0
        self.S[:, S_V1] = self.S[:, S_Z1] = angle * self.config.gains()[G_MPR]

    def update(self, y, v) -> np.ndarray:
        """One sample: encoder angle(s) ``y`` and reference(s) ``v`` in rad -> volts."""
        Y = np.broadcast_to(np.asarray(y, dtype=float), (self.n,))
        V = np.broadcast_to(np.asarray(v, dtype=float), (self.n,))
        controller_step_batch(
            self.S, self.G, np.ascontiguousarray(Y), np.ascontiguousarray(V), self._out
        )
        return self._out.copy()

    def state(self, i: int = 0) -> dict[str, float]:
        return dict(zip(STATE_FIELDS, self.S[i].tolist(), strict=True))
