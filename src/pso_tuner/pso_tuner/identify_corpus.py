"""Recordings the identification did not design, made the way another tool would.

A test of :mod:`pso_tuner.identify` on the project's own experiment, simulated by the
plant's own integrator, proves little: the fit could lean on the profile, or on the
discretisation it shares with the data. Here each recording comes from

- an integrator of its own (:func:`fine_sample`): 64 RK4 sub-steps per sample (the
  node's default is 4), a reversal ends the sub-step at w = 0 by linear
  interpolation (the node locates it by regula falsi), the same physics (model.md
  "Plant": Stribeck curve, Karnopp stick test, ripple locked to the angle, load);
- an experiment of another design (:data:`DESIGNS`): a PD position loop, a PI
  velocity loop, open-loop voltage pulses and sweeps, or the project's ADRC tracking
  steps, ramps and sines; the command saturates at the driver's limit where the design
  asks more;
- an encoder of its own kind: quantised, with Gaussian noise of a given number of
  counts, its velocity the angle's backward difference (a drive's usual estimate),
  never exactly the state;
- times like a realtime graph's: each sample's stamp on the nominal grid (or with
  timer jitter), its receive time later by a random transport delay, the voltage that
  answers it received later still.

:func:`write_bag` writes such a recording with the ``rosbags`` writer (not this
project's): ``/encoder`` (JointState) and one voltage topic (``/applied_voltage`` or
``/motor_voltage``, Float64), nothing else. Everything is in the plant's model units
inside, SI at the edge, as the plant node does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from theodolite_plant.config import PlantConfig

SUBSTEPS = 64
DESIGNS = ("pd", "velocity", "openloop", "adrc")


@dataclass
class Case:
    """One recording to make: the true plant, the design, the encoder and the clock."""

    name: str
    design: str
    plant: PlantConfig
    seed: int
    duration: float = 40.0
    noise_counts: float = 0.0
    jitter: bool = False
    voltage_topic: str = "applied_voltage"  # or "motor_voltage" (the command only)
    truth: dict = field(default_factory=dict)
    reference: np.ndarray | None = None  # the design's reference (pd, velocity), model units


@dataclass
class Run:
    """A simulated recording, SI: per sample k its stamp, receive time, encoder angle
    and velocity; the command answering it and the voltage applied from k to k+1."""

    t: np.ndarray  # s, stamp
    log: np.ndarray  # s, receive time of the encoder message
    u_log: np.ndarray  # s, receive time of the voltage message
    theta: np.ndarray  # rad, encoder
    omega: np.ndarray  # rad/s, encoder (backward difference)
    u_cmd: np.ndarray  # V
    u_applied: np.ndarray  # V
    x_true: np.ndarray  # rad, the true angle
    w_true: np.ndarray  # rad/s, the true velocity


@njit(cache=True)
def _acc(x1, x2, u, d, p):
    kt_ra, ke, kv, J, fc, fs, ws, A, N, phi, tl, rad = (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11],
    )  # fmt: skip
    tf = (fc + (fs - fc) * math.exp(-((x2 / ws) ** 2))) * d
    tw = A * math.sin(N * x1 * rad + phi)
    return (kt_ra * (u - ke * x2) - kv * x2 - tf - tw - tl) / J


@njit(cache=True)
def fine_sample(x, u, p):
    """One sample of ``p[12]`` seconds with voltage ``u`` held, in SUBSTEPS RK4 steps
    (state ``x`` = angle, velocity in model units, in place)."""
    dt = p[12] / SUBSTEPS
    x1, x2 = x[0], x[1]
    for _ in range(SUBSTEPS):
        if x2 == 0.0:
            td = p[0] * u - p[7] * math.sin(p[8] * x1 * p[11] + p[9]) - p[10]
            if abs(td) <= p[5]:
                continue
            d = 1.0 if td > 0 else -1.0
        else:
            d = 1.0 if x2 > 0 else -1.0
        k1x, k1v = x2, _acc(x1, x2, u, d, p)
        k2x, k2v = x2 + 0.5 * dt * k1v, _acc(x1 + 0.5 * dt * k1x, x2 + 0.5 * dt * k1v, u, d, p)
        k3x, k3v = x2 + 0.5 * dt * k2v, _acc(x1 + 0.5 * dt * k2x, x2 + 0.5 * dt * k2v, u, d, p)
        k4x, k4v = x2 + dt * k3v, _acc(x1 + dt * k3x, x2 + dt * k3v, u, d, p)
        n1 = x1 + dt / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        n2 = x2 + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if n2 * d < 0.0:  # reversed inside the sub-step: stop there, at w = 0
            frac = x2 / (x2 - n2)
            x1, x2 = x1 + frac * (n1 - x1), 0.0
        else:
            x1, x2 = n1, n2
    x[0], x[1] = x1, x2


def plant_vector(c: PlantConfig) -> np.ndarray:
    """The coefficients :func:`fine_sample` takes (constant load only)."""
    return np.array(
        [c.kT / c.ra, c.ke, c.kv, c.J, c.fc, c.fs, c.omega_s, c.ripple_amplitude,
         float(c.ripple_teeth), c.ripple_phase, c.load_torque, c.rad_per_model,
         c.sample_time],
        dtype=float,
    )  # fmt: skip


# -- experiment designs: each a function (k, encoder angle in model units) -> command V


def _segments(rng, pieces, h):
    """A reference (model units, per sample) from (kind, size, seconds) pieces."""
    out, pos = [], 0.0
    for kind, size, seconds in pieces:
        n = max(1, int(round(seconds / h)))
        s = np.arange(1, n + 1) * h
        if kind == "hold":
            seg = np.full(n, pos + size)
        elif kind == "ramp":  # size = speed
            seg = pos + size * s
        elif kind == "sine":  # size = amplitude; 1/seconds Hz... one period
            seg = pos + size * np.sin(2 * math.pi * s / seconds)
        else:
            raise ValueError(kind)
        out.append(seg)
        pos = float(seg[-1])
    return np.concatenate(out)


def _ripple_period(plant: PlantConfig) -> float:
    """The ripple's period in model units (it is locked to the physical angle)."""
    return 2.0 * math.pi / max(plant.ripple_teeth, 1) * plant.model_per_rad


def _position_profile(rng, plant: PlantConfig, duration, h):
    """Steps of both signs, slow triangles through zero speed (around the Stribeck
    speed), constant-speed runs of 1 and 2 model units/s each over 1.5 ripple periods
    or more, in a random order (each block once before any repeats)."""
    ws, period = plant.omega_s, _ripple_period(plant)
    pieces = []
    blocks = [
        [("hold", s * rng.uniform(0.2, 0.6), 1.2) for s in (1, -1, -1, 1)],
        [("ramp", s * ws * rng.uniform(0.6, 1.5), 2.0) for s in (1, -1, -1, 1)],
        [("ramp", s * v, max(2.5, 1.5 * period / v)) for v in (1.0, 2.0) for s in (1, -1)],
        [("sine", rng.uniform(0.05, 0.2), rng.uniform(1.5, 3.0)) for _ in range(2)],
    ]
    while sum(p[2] for p in pieces) < duration:
        for i in rng.permutation(len(blocks)):
            pieces += blocks[i]
    return _segments(rng, pieces, h)[: int(round(duration / h))]


class _PD:
    def __init__(self, ref, kp, kd):
        self.ref, self.kp, self.kd, self.prev = ref, kp, kd, None

    def __call__(self, k, y, h):
        w = 0.0 if self.prev is None else (y - self.prev) / h
        self.prev = y
        return self.kp * (self.ref[k] - y) - self.kd * w


class _VelocityPI:
    """A velocity loop on the backward difference, filtered over ``tau``."""

    def __init__(self, wref, kp, ki, tau=0.005):
        self.wref, self.kp, self.ki, self.tau = wref, kp, ki, tau
        self.prev, self.w, self.i = None, 0.0, 0.0

    def __call__(self, k, y, h):
        raw = 0.0 if self.prev is None else (y - self.prev) / h
        self.prev = y
        self.w += (raw - self.w) * h / (self.tau + h)
        e = self.wref[k] - self.w
        self.i = float(np.clip(self.i + self.ki * e * h, -9.0, 9.0))
        return self.kp * e + self.i


def _velocity_profile(rng, plant: PlantConfig, duration, h):
    n = int(round(duration / h))
    t = np.arange(n) * h
    ws, period = plant.omega_s, _ripple_period(plant)
    slow = ws * rng.uniform(1.0, 1.8) * np.sin(2 * math.pi * t / rng.uniform(3.0, 5.0))
    fast_w = rng.uniform(1.5, 2.5)  # each plateau over 3 ripple periods or more
    fast = fast_w * np.sign(np.sin(2 * math.pi * t / max(3.0, 6 * period / fast_w)))
    sweep = rng.uniform(0.5, 1.0) * np.sin(2 * math.pi * t / rng.uniform(2.0, 3.0))
    part = (t // 5.0).astype(int) % 3
    return np.where(part == 0, slow, np.where(part == 1, fast, sweep))


def _openloop_profile(rng, plant: PlantConfig, duration, h):
    """Voltage pulses of both signs above the breakaway, slow voltage triangles
    through it and constant voltages that run the axis over three ripple periods,
    alternating so that the axis stays near where it started."""
    brk = plant.fs * plant.ra / plant.kT
    D = plant.kv + plant.kT * plant.ke / plant.ra
    pieces, n_total = [], int(round(duration / h))
    while sum(len(p) for p in pieces) < n_total:
        volts = min(plant.U0, brk * rng.uniform(1.2, 1.5))
        speed = max((plant.kT / plant.ra * volts - plant.fc) / D, 0.1)
        n = int(min(4.0, 3 * _ripple_period(plant) / speed) / h)
        pieces += [np.full(n, volts), np.zeros(int(0.3 / h)), np.full(n, -volts)]
        amp = min(8.5, brk * rng.uniform(1.1, 1.6))
        n = int(rng.uniform(0.15, 0.4) / h)
        pieces += [
            np.full(n, amp),
            np.zeros(int(0.3 / h)),
            np.full(n, -amp),
            np.zeros(int(0.3 / h)),
        ]
        n = int(rng.uniform(1.5, 3.0) / h)
        tri = brk * rng.uniform(1.0, 1.3) * np.sin(np.linspace(0, 2 * math.pi, n))
        pieces.append(tri)
    return np.concatenate(pieces)[:n_total]


def _controller(case: Case, rng, h):
    p = case.plant
    if case.design == "pd":
        ref = case.reference
        if ref is None:
            ref = _position_profile(rng, p, case.duration, h)
        return _PD(ref, kp=rng.uniform(100, 200), kd=rng.uniform(4, 8))
    if case.design == "velocity":
        wref = case.reference
        if wref is None:
            wref = _velocity_profile(rng, p, case.duration, h)
        return _VelocityPI(wref, kp=rng.uniform(15, 30), ki=rng.uniform(100, 300))
    if case.design == "openloop":
        volts = _openloop_profile(rng, p, case.duration, h)
        return lambda k, y, h: float(volts[k])
    if case.design == "adrc":
        return _adrc(case, rng, h)
    raise ValueError(f"unknown design {case.design!r} (one of {', '.join(DESIGNS)})")


def _adrc(case: Case, rng, h):
    from adrc_controller.config import ControllerConfig
    from adrc_controller.controller import Controller

    p = case.plant
    cfg = ControllerConfig(
        model_units=p.model_units, law="nlsef", eso="linear", omega_o=40.0,
        omega_c=rng.uniform(10.0, 20.0), alpha1=1.0, alpha2=1.0, r=50.0, b0=p.b,
    )  # fmt: skip
    ctrl = Controller(cfg)
    ref = _position_profile(rng, p, case.duration, h) * p.rad_per_model

    def law(k, y, h):
        return float(ctrl.update(y * p.rad_per_model, ref[k])[0])

    return law


def simulate(case: Case) -> Run:
    """Run ``case``: the loop at 1 kHz, the command answering sample k held to k+1."""
    p = case.plant
    rng = np.random.default_rng(case.seed)
    h = p.sample_time
    n = int(round(case.duration / h))
    law = _controller(case, rng, h)
    vec = plant_vector(p)
    q = p.encoder_resolution  # rad
    sd = case.noise_counts * q
    x = np.zeros(2)
    theta = np.empty(n)
    xt, wt = np.empty(n), np.empty(n)
    u_cmd, u_app = np.empty(n), np.empty(n)
    rad = p.rad_per_model
    for k in range(n):
        xt[k], wt[k] = x[0] * rad, x[1] * rad
        y = xt[k] + (rng.normal(0.0, sd) if sd else 0.0)
        theta[k] = math.floor(y / q + 0.5) * q if q > 0 else y
        u_cmd[k] = law(k, theta[k] * p.model_per_rad, h)
        u_app[k] = min(max(u_cmd[k], -p.U0), p.U0)
        fine_sample(x, u_app[k], vec)
    omega = np.concatenate(([0.0], np.diff(theta) / h))
    t = np.arange(n) * h
    if case.jitter:
        t = t + rng.normal(0.0, 50e-6, n)  # a wall-clock sampler's stamp
        delay = 0.2e-3 + rng.exponential(0.4e-3, n) + (rng.random(n) < 0.01) * 3e-3
    else:
        delay = np.full(n, 0.2e-3)
    log = np.maximum.accumulate(t + delay)
    # the voltage answering sample k arrives after it and before sample k + 1's
    u_log = log + 0.1e-3 + rng.exponential(0.2e-3, n)
    u_log[:-1] = np.minimum(u_log[:-1], log[1:] - 1e-6)
    u_log = np.maximum(u_log, log + 1e-7)
    return Run(t, log, u_log, theta, omega, u_cmd, u_app, xt, wt)


def write_bag(run: Run, case: Case, path) -> None:
    """``run`` as a rosbag2 MCAP bag written by ``rosbags``: ``/encoder`` and the
    case's voltage topic, receive times as the log times, nothing else."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Float64 = ts.types["std_msgs/msg/Float64"]
    volts = run.u_applied if case.voltage_topic == "applied_voltage" else run.u_cmd
    offset = 1_000_000_000_000  # stamps from a wall clock's epoch, not from 0
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        enc = w.add_connection("/encoder", JointState.__msgtype__, typestore=ts)
        vc = w.add_connection(f"/{case.voltage_topic}", Float64.__msgtype__, typestore=ts)
        events = []
        for k in range(len(run.t)):
            ns = offset + int(round(run.t[k] * 1e9))
            msg = JointState(
                header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                name=["axis"],
                position=np.array([run.theta[k]]),
                velocity=np.array([run.omega[k]]),
                effort=np.array([], dtype=float),
            )
            events.append((offset + int(round(run.log[k] * 1e9)), 0, enc, msg))
            events.append(
                (offset + int(round(run.u_log[k] * 1e9)), 1, vc, Float64(data=float(volts[k])))
            )
        events.sort(key=lambda e: (e[0], e[1]))
        for log_ns, _, conn, msg in events:
            w.write(conn, log_ns, ts.serialize_cdr(msg, conn.msgtype))


def corpus(n: int = 24, seed: int = 2026, duration: float = 40.0) -> list[Case]:
    """The benchmark's recordings: the designs in turn, both model units, encoder noise
    of 0, 1 or 2 counts, jittered times for about half, the command alone (saturated
    where the design asks more than U0) for about a third, plants within +-50 % of
    Table 1. Deterministic in ``seed``."""
    from .identify import random_plant

    rng = np.random.default_rng(seed)
    cases = []
    for i in range(n):
        units = ("si", "paper")[(i // len(DESIGNS)) % 2]
        base = PlantConfig(model_units=units)
        truth = random_plant(rng, base)
        cases.append(
            Case(
                name=f"{i:02d}-{DESIGNS[i % len(DESIGNS)]}-{units}",
                design=DESIGNS[i % len(DESIGNS)],
                plant=base.replace(**truth),
                seed=int(rng.integers(2**31)),
                duration=duration,
                noise_counts=float(rng.choice([0.0, 1.0, 2.0])),
                jitter=bool(rng.random() < 0.5),
                voltage_topic="motor_voltage" if rng.random() < 0.35 else "applied_voltage",
                truth=truth,
            )
        )
    return cases


def slow_sliding_seconds(run: Run, plant: PlantConfig) -> float:
    """Time the true shaft slid below twice the Stribeck speed."""
    w = np.abs(run.w_true) * plant.model_per_rad
    return float(np.sum((w > 0) & (w < 2 * plant.omega_s)) * plant.sample_time)
