"""The batch simulator against the node's loop, written out with the library classes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adrc_controller.config import G_B1, ControllerConfig
from adrc_controller.controller import S_Z3, Controller
from adrc_controller.reference import reference_at
from pso_tuner import sim
from theodolite_common import metrics
from theodolite_common.units import model_per_rad
from theodolite_plant.config import PlantConfig
from theodolite_plant.model import Plant

N = 400  # samples: long enough for breakaway, stick and the law to act


def scalar_loop(plant_cfg, ctrl_cfg, ref, initial=0.0):
    """The node's sample k, one episode, with the Plant / Controller classes."""
    p, c = Plant(plant_cfg), Controller(ctrl_cfg)
    p.reset(initial)
    c.reset(initial)
    out = {k: [] for k in ("y", "u", "theta", "z3")}
    for k in range(ref.size):
        out["theta"].append(p.truth()["theta"][0])
        y, _ = p.measure()
        u = c.update(y, ref[k])
        out["u"].append(p.step(u)[0])
        out["y"].append(y[0])
        out["z3"].append(c.S[0, S_Z3])
    return {k: np.array(v) for k, v in out.items()}


LAWS = {
    "nlsef": ControllerConfig(law="nlsef"),
    "ntsm": ControllerConfig(law="ntsm", beta1=31.2358, beta2=141.5187, beta3=6579.2368),
}


@pytest.mark.parametrize("friction", ["stick", "slide"])
@pytest.mark.parametrize("law", list(LAWS))
def test_batch_equals_the_scalar_loop_bit_for_bit(friction, law):
    # noise on, so the draw order (one per sample, common to the batch) is checked too
    plant = PlantConfig(friction=friction, encoder_noise=math.radians(1e-3), noise_seed=7)
    ref = np.full(N, math.radians(0.4))
    want = scalar_loop(plant, LAWS[law], ref)
    tr = sim.run_traces(sim.make_batch(plant, LAWS[law], ref), record_state=True)
    np.testing.assert_array_equal(tr.y[0], want["y"])
    np.testing.assert_array_equal(tr.u[0], want["u"])
    np.testing.assert_array_equal(tr.theta[0], want["theta"])
    np.testing.assert_array_equal(tr.state[0, :, S_Z3], want["z3"])


def test_every_candidate_runs_its_own_gains_and_plant():
    ref = np.full(N, math.radians(0.4))
    cfgs = [LAWS["nlsef"], LAWS["ntsm"], LAWS["nlsef"].replace(beta1=80.0, model_units="si")]
    plants = [PlantConfig(), PlantConfig(friction="slide"), PlantConfig(model_units="si")]
    tr = sim.run_traces(sim.make_batch(plants, cfgs, ref))
    for i in range(3):
        want = scalar_loop(plants[i], cfgs[i], ref)
        np.testing.assert_array_equal(tr.u[i], want["u"])
    assert not np.array_equal(tr.u[0], tr.u[2])


def test_reference_of_sample_k_is_taken_at_k_times_T_and_a_ramp_starts_at_the_start():
    start, target, rate = math.radians(1.0), math.radians(1.5), math.radians(0.3)
    ref = np.array([reference_at("ramp", k * 0.001, target, rate, start) for k in range(N)])
    assert ref[0] == start and ref[1] == pytest.approx(start + rate * 0.001)
    cfg = ControllerConfig(eso="linear", omega_o=10.0)
    tr = sim.run_traces(sim.make_batch(PlantConfig(), cfg, ref, initial_angle=start))
    np.testing.assert_array_equal(tr.v[0], ref)
    want = scalar_loop(PlantConfig(), cfg, ref, initial=start)
    np.testing.assert_array_equal(tr.u[0], want["u"])
    assert tr.theta[0, 0] == pytest.approx(start, abs=1e-15)


def test_unlimited_variant_passes_the_commanded_voltage_through():
    ref = np.full(N, math.radians(1.5))
    cfg = ControllerConfig(eso="linear", omega_o=15.0, omega_c=20.0, voltage_limit=math.inf)
    tr = sim.run_traces(sim.make_batch(PlantConfig(U0=1e9), cfg, ref))
    assert np.max(np.abs(tr.u_cmd[0])) > 9.0
    np.testing.assert_array_equal(tr.u[0], tr.u_cmd[0])
    limited = sim.run_traces(sim.make_batch(PlantConfig(), cfg.replace(voltage_limit=9.0), ref))
    assert np.max(np.abs(limited.u[0])) == 9.0


def _swarm(n=6, seed=3):
    rng = np.random.default_rng(seed)
    G = np.tile(LAWS["ntsm"].gains(), (n, 1))
    G[:, G_B1] = rng.uniform(1, 200, n)
    G[:, G_B1 + 1] = rng.uniform(1, 5000, n)
    G[:, G_B1 + 2] = rng.uniform(1, 20000, n)
    return sim.make_batch(PlantConfig(), G, np.full(N, math.radians(0.4)))


def test_fast_path_itae_equals_the_metric_on_the_traces():
    batch = _swarm()
    fast = sim.run_itae(batch)
    tr = sim.run_traces(batch)
    for i in range(batch.n):
        assert fast[i] == pytest.approx(metrics.itae(tr.t, tr.v[i], tr.y[i]), rel=1e-12)


def test_early_exit_is_exact_below_the_bound_and_a_lower_bound_above_it():
    batch = _swarm()
    full = sim.run_itae(batch)
    bound = full.copy()
    bound[::2] *= 0.5  # these are sure to exceed their bound
    W, used = sim.run_itae(batch, bound=bound, return_used=True)
    for i in range(batch.n):
        if i % 2:
            assert W[i] == full[i] and used[i] == N
        else:
            assert bound[i] < W[i] <= full[i] and used[i] < N


def test_inactive_candidates_are_not_simulated():
    batch = _swarm()
    active = np.array([True, False, True, False, True, True])
    W, used = sim.run_itae(batch, active, return_used=True)
    assert np.all(np.isinf(W[~active])) and np.all(used[~active] == 0)
    np.testing.assert_array_equal(W[active], sim.run_itae(batch)[active])


def test_batch_rows_must_agree():
    cfgs = [LAWS["nlsef"]] * 3
    with pytest.raises(ValueError):
        sim.make_batch([PlantConfig()] * 2, cfgs, np.zeros(10))
    with pytest.raises(ValueError):
        sim.make_batch(PlantConfig(), cfgs, np.zeros(10), n_samples=20)


def _fixed_step_loop(plant_cfg, c: ControllerConfig, ref):
    """Controller and plant as one fixed-step simulation of the continuous-time loop,
    written out from the blocks (not from controller_step): at t_k the law acts on the
    states at t_k; then observer and TD take one Euler step with t_k's measurement,
    voltage and reference, and the plant one step with that voltage."""
    from adrc_controller.controller import limit
    from adrc_controller.eso import eso_update
    from adrc_controller.nlsef import nlsef_law
    from adrc_controller.td import td_update

    p, k = Plant(plant_cfg), model_per_rad(c.model_units)
    (b1, b2, b3), (kp, kd) = c.beta, c.kp_kd
    z1 = z2 = z3 = v1 = v2 = 0.0
    ys, us = [], []
    for j in range(ref.size):
        y = p.measure()[0][0]
        u = limit(nlsef_law(v1, v2, z1, z2, z3, kp, kd, c.alpha1, c.alpha2, c.delta, c.b0)[0],
                  c.voltage_limit)  # fmt: skip
        us.append(p.step(u)[0])
        ys.append(y)
        z1, z2, z3 = eso_update(z1, z2, z3, y * k, u, b1, b2, b3, c.delta, c.b0, c.sample_time,
                                False)  # fmt: skip
        v1, v2, _ = td_update(v1, v2, ref[j] * k, c.r, c.h0, c.sample_time)
    return np.array(ys), np.array(us)


def test_a_controller_one_sample_late_is_the_fixed_step_simulation_of_the_loop():
    # reading R1 of the paper study (theodolite_report.paper_readings)
    plant = PlantConfig(
        friction="stick", substeps=1, encoder_noise=math.radians(1e-3), noise_seed=3
    )
    ref = np.full(N, math.radians(0.4))
    want_y, want_u = _fixed_step_loop(plant, LAWS["nlsef"], ref)
    batch = sim.make_batch(plant, LAWS["nlsef"], ref, input_delay=1)
    tr = sim.run_traces(batch)
    np.testing.assert_array_equal(tr.y[0], want_y)  # same blocks, same arithmetic
    np.testing.assert_array_equal(tr.u[0], want_u)
    itae = np.sum(tr.t * np.abs(ref - tr.y[0])) * plant.sample_time  # the fast path too
    assert sim.run_itae(batch)[0] == pytest.approx(itae, rel=1e-12)
    # a loop that moved, and another loop than the sampled controller's
    assert np.degrees(want_y[-1]) > 0.2
    plain = sim.run_traces(sim.make_batch(plant, LAWS["nlsef"], ref))
    assert np.max(np.abs(plain.u[0] - tr.u[0])) > 1e-3
    with pytest.raises(ValueError, match="input_delay must be 0 or 1"):
        sim.make_batch(plant, LAWS["nlsef"], ref, input_delay=2)
