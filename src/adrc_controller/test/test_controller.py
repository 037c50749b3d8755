"""controller_step: composition order, the limit, batches, bumpless reconfiguration."""

import math

import numpy as np
import pytest

from adrc_controller import controller as ctl
from adrc_controller.config import ControllerConfig
from adrc_controller.controller import (
    N_STATE,
    S_U,
    S_UCMD,
    S_V1,
    S_Z1,
    STATE_FIELDS,
    Controller,
    controller_step,
    controller_step_batch,
    limit,
)
from adrc_controller.eso import eso_update
from adrc_controller.nlsef import nlsef_law
from adrc_controller.ntsm import ntsm_law
from adrc_controller.td import td_update

CONFIGS = [
    ControllerConfig(),
    ControllerConfig(law="ntsm", beta1=31.2358, beta2=141.5187, beta3=6579.2368),
    ControllerConfig(eso="linear", omega_o=20.0, omega_c=5.0),
    ControllerConfig(law="ntsm", eso="linear", omega_o=50.0, ntsm_phi=0.01, model_units="si"),
    ControllerConfig(voltage_limit=math.inf, r=0.2),
]


def _signals(n, seed):
    rng = np.random.default_rng(seed)
    y = np.cumsum(rng.normal(scale=1e-4, size=n))  # rad, a wandering measurement
    v = np.where(np.arange(n) > n // 4, math.radians(0.4), 0.0)
    return y, v


def test_order_of_operations_matches_model_md():
    # ESO with y_k and the voltage applied last sample, TD with v_k, law on the new
    # state, then the limit; the limited voltage is what the ESO gets next sample.
    c = CONFIGS[1]
    g = c.gains()
    S = np.zeros(N_STATE)
    z, v12, u_prev = (0.0, 0.0, 0.0), (0.0, 0.0), 0.0
    k = math.degrees(1.0)
    for y, v in zip(*_signals(400, 1), strict=True):
        z = eso_update(*z, y * k, u_prev, *c.beta, c.delta, c.b0, c.sample_time, False)
        v1, v2, fh = td_update(*v12, v * k, c.r, c.h0, c.sample_time)
        v12 = (v1, v2)
        u, _ = ntsm_law(
            v1,
            v2,
            fh,
            *z,
            c.ntsm_beta,
            c.ntsm_p,
            c.ntsm_q,
            c.ntsm_k,
            c.ntsm_lg,
            c.ntsm_eta,
            c.ntsm_phi,
            c.b0,
        )
        u_prev = min(max(u, -9.0), 9.0)
        assert controller_step(S, g, y, v) == u_prev
        assert S[S_UCMD] == u and S[S_U] == u_prev


def test_nlsef_branch():
    c = CONFIGS[0]
    S = np.zeros(N_STATE)
    out = controller_step(S, c.gains(), 0.0, math.radians(0.4))
    k = math.degrees(1.0)
    v1, v2, _ = td_update(0.0, 0.0, math.radians(0.4) * k, c.r, c.h0, c.sample_time)
    u, u0 = nlsef_law(v1, v2, 0.0, 0.0, 0.0, 25.0, 10.0, 0.75, 1.25, 0.2, 1.7)
    assert out == pytest.approx(u) and S[ctl.S_U0] == pytest.approx(u0)


def test_limit():
    assert limit(12.0, 9.0) == 9.0 and limit(-12.0, 9.0) == -9.0 and limit(3.0, 9.0) == 3.0
    assert limit(math.nan, 9.0) == 0.0  # a broken law must not drive the motor
    assert limit(math.inf, 9.0) == 9.0 and limit(5.0, math.inf) == 5.0


def test_batch_of_n_equals_n_singles():
    n, steps = len(CONFIGS), 1500
    G = np.array([c.gains() for c in CONFIGS])
    S_batch = np.zeros((n, N_STATE))
    S_single = np.zeros((n, N_STATE))
    Y = np.array([_signals(steps, seed)[0] for seed in range(n)])
    V = np.array([_signals(steps, seed)[1] * (seed + 1) for seed in range(n)])
    out = np.zeros(n)
    for k in range(steps):
        controller_step_batch(S_batch, G, Y[:, k].copy(), V[:, k].copy(), out)
        for i in range(n):
            assert controller_step(S_single[i], G[i], Y[i, k], V[i, k]) == out[i]
    assert np.array_equal(S_batch, S_single)  # bit for bit, every state


def test_controller_class_batch_equals_singles():
    c = CONFIGS[2]
    batch = Controller(c, n=3)
    singles = [Controller(c) for _ in range(3)]
    y = np.array([_signals(800, s)[0] for s in range(3)])
    v = _signals(800, 0)[1]
    for k in range(800):
        u = batch.update(y[:, k], v[k])
        for i in range(3):
            assert singles[i].update(y[i, k], v[k])[0] == u[i]
    assert batch.state(2) == singles[2].state(0)
    assert list(batch.state(0)) == list(STATE_FIELDS)


@pytest.mark.parametrize(("old", "new"), [(0, 1), (1, 0), (0, 2), (2, 3)])
def test_reconfigure_is_bumpless(old, new):
    # configure keeps every state; the first output after it is what the new law and
    # gains compute from that state (no reset, no transient of its own)
    y, v = _signals(1200, 4)
    c = Controller(CONFIGS[old])
    for k in range(600):
        c.update(y[k], v[k])
    kept = c.S[0].copy()
    c.configure(CONFIGS[new])
    if CONFIGS[new].model_units != CONFIGS[old].model_units:
        scale = CONFIGS[new].gains()[ctl.G_MPR] / CONFIGS[old].gains()[ctl.G_MPR]
        # the state is in model units: a unit change keeps the physical estimate
        assert c.S[0, S_Z1] == pytest.approx(kept[S_Z1] * scale)
        kept[[ctl.S_V1, ctl.S_V2, ctl.S_FH, ctl.S_Z1, ctl.S_Z2, ctl.S_Z3, ctl.S_U0]] *= scale
    assert np.allclose(c.S[0], kept, rtol=1e-15, atol=0)
    expected = controller_step(kept.copy(), CONFIGS[new].gains(), y[600], v[600])
    assert c.update(y[600], v[600])[0] == expected


def test_reset_puts_the_loop_at_rest_at_an_angle():
    c = Controller(CONFIGS[0])
    for _ in range(100):
        c.update(1e-3, 0.01)
    c.reset(0.005)
    s = c.state()
    assert s["v1"] == s["z1"] == pytest.approx(math.degrees(0.005))
    assert all(s[f] == 0.0 for f in STATE_FIELDS if f not in ("v1", "z1"))
    # at rest on the target: nothing to do
    assert c.update(0.005, 0.005)[0] == pytest.approx(0.0, abs=1e-12)
    assert c.S[0, S_V1] == pytest.approx(math.degrees(0.005))
