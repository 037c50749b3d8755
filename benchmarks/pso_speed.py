"""Paper-scale PSO wall time against the plain scalar per-episode loop.

    .venv/bin/python benchmarks/pso_speed.py             # the two times and their ratio
    .venv/bin/python benchmarks/pso_speed.py --compare   # also the means that were tried

1. The tuning the report runs: S4, NTSM-ADRC, D = 3 ESO gains, G = 250 iterations of
   m = 30 particles, 5 s episodes at 1 kHz, the scenario's plant (default sub-steps),
   with the batch simulator's fast path (numba, ``prange`` over the particles, the time
   loop inside each, exact early exit).
2. The same model as a plain scalar loop: one episode at a time, a Python loop over the
   samples calling ``Plant.measure`` / ``Controller.update`` / ``Plant.step``. A few
   episodes are timed and the total for G x m episodes is extrapolated (it would take
   over an hour to run); the script says so.

The machine is shared: the load average is printed before and after, and the best of
``--repeat`` PSO runs is the one compared. ``--markdown FILE`` puts this run's output
into FILE between the ``pso_speed.py`` markers (docs/report/SPEED.md), so the figures
there are always those of a run, never typed in.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import platform
import sys
import time

import numpy as np
from numba import get_num_threads, njit, threading_layer

from adrc_controller.controller import Controller, controller_step
from pso_tuner import objective, scenario, sim, tuning
from theodolite_plant.config import P_H, P_RAD
from theodolite_plant.model import Plant, encoder_reading, plant_sample

GOAL_SECONDS = 10.0
GOAL_RATIO = 30.0
BEGIN = "<!-- pso_speed.py --markdown: begin -->"
END = "<!-- pso_speed.py --markdown: end -->"


class Tee:
    """stdout that also keeps what was printed, for ``--markdown``."""

    def __init__(self, out):
        self.out, self.parts = out, []

    def write(self, text):
        self.parts.append(text)
        return self.out.write(text)

    def flush(self):
        self.out.flush()


def write_markdown(path: str, text: str, argv: list[str]) -> None:
    """Replace the block between the markers in ``path`` by this run's output."""
    with open(path, encoding="utf-8") as f:
        doc = f.read()
    if BEGIN not in doc or END not in doc:
        raise SystemExit(f"pso_speed.py: {path} has no {BEGIN} ... {END} block")
    head, rest = doc.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    cmd = " ".join(["benchmarks/pso_speed.py", *argv])
    block = f"{BEGIN}\n`{cmd}`, {time.strftime('%Y-%m-%d')}:\n\n```text\n{text.strip()}\n```\n{END}"
    with open(path, "w", encoding="utf-8") as f:
        f.write(head + block + tail)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            names = [ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return f"{os.cpu_count()} CPUs ({cpu}), Python {platform.python_version()}"


def load() -> str:
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def setup(args):
    sc = scenario.load("S4")
    if args.friction:
        sc = sc.variant(friction=args.friction)
    if args.substeps:  # the count in force for either friction model
        plant = sc.plant.replace(substeps=args.substeps, substeps_slide=args.substeps)
        sc = sc.replace(plant=plant)
    settings = sc.pso.replace(iterations=args.iterations, particles=args.particles)
    base = sc.candidate(sc.pso_tune).controller
    ref = sc.reference.series(sc.n_samples(sc.pso_duration), sc.sample_time)
    return sc, settings, base, ref


def scalar_episode(plant_cfg, ctrl_cfg, ref) -> float:
    """One episode the plain way: class methods, a Python loop over the samples."""
    plant, ctrl = Plant(plant_cfg), Controller(ctrl_cfg)
    plant.reset(0.0)
    ctrl.reset(0.0)
    T = plant_cfg.sample_time
    acc = 0.0
    for k in range(ref.size):
        acc += k * T * abs(ref[k] - plant.truth()["theta"][0])
        y, _ = plant.measure()
        plant.step(ctrl.update(y, ref[k]))
    return acc * T


# --- the means that were tried (--compare); same library functions, other loop shapes


@njit(cache=True)
def _serial_particles(G, C, R, V, NOISE, X0, S0, n_samples, W):
    """Particles one after the other, each with its whole time loop (one core)."""
    c, res, v, noise = C[0], R[0], V[0], NOISE[0]
    T, to_rad = c[P_H], c[P_RAD]
    for i in range(W.shape[0]):
        x, S = X0[0].copy(), S0[0].copy()
        acc = 0.0
        for k in range(n_samples):
            t = k * T
            acc += t * abs(v[k] - x[0] * to_rad)
            y, _ = encoder_reading(x[0], x[1], noise[k], res, c)
            plant_sample(x, controller_step(S, G[i], y, v[k]), t, c)
        W[i] = acc * T


@njit(cache=True)
def _serial_time_outer(G, C, R, V, NOISE, X0, S0, n_samples, W):
    """The swarm stepped together, sample by sample (the vectorised-numpy shape)."""
    n = W.shape[0]
    c, res, v, noise = C[0], R[0], V[0], NOISE[0]
    T, to_rad = c[P_H], c[P_RAD]
    X = np.empty((n, 2))
    S = np.empty((n, S0.shape[1]))
    for i in range(n):
        X[i], S[i] = X0[0], S0[0]
    acc = np.zeros(n)
    for k in range(n_samples):
        t = k * T
        for i in range(n):
            acc[i] += t * abs(v[k] - X[i, 0] * to_rad)
            y, _ = encoder_reading(X[i, 0], X[i, 1], noise[k], res, c)
            plant_sample(X[i], controller_step(S[i], G[i], y, v[k]), t, c)
    for i in range(n):
        W[i] = acc[i] * T


_BATCH = None


def _worker_half(G):
    W = np.empty(G.shape[0])
    b = _BATCH
    _serial_particles(G, b.C, b.R, b.V, b.NOISE, b.X0, b.S0, b.n_samples, W)
    return W


def compare(sc, settings, base, ref, swarms: int = 4):
    """Time one swarm evaluation (m episodes) with each loop shape."""
    global _BATCH
    rng = np.random.default_rng(0)
    lo, hi = np.array(settings.lower), np.array(settings.upper)
    fit = objective.EpisodeFitness(
        sim.make_batch(sc.plant, np.tile(base.gains(), (settings.particles, 1)), ref),
        settings.parameters,
        base,
    )
    pos = lo + rng.random((settings.particles, 3)) * (hi - lo)
    G = fit.gain_rows(pos)
    b = fit.batch
    b.G = np.ascontiguousarray(G)
    _BATCH = b
    W = np.empty(G.shape[0])

    def best_of(fn):
        fn()  # compile / load from cache
        times = []
        for _ in range(swarms):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return min(times)

    rows = [
        (
            "numba prange over particles, time loop inside (chosen)",
            best_of(lambda: sim.run_itae(b)),
        ),
        (
            "numba, particles in series, time loop inside (1 core)",
            best_of(
                lambda: _serial_particles(b.G, b.C, b.R, b.V, b.NOISE, b.X0, b.S0, b.n_samples, W)
            ),
        ),
        (
            "numba, swarm stepped together per sample (1 core)",
            best_of(
                lambda: _serial_time_outer(b.G, b.C, b.R, b.V, b.NOISE, b.X0, b.S0, b.n_samples, W)
            ),
        ),
    ]
    ctx = mp.get_context("fork")
    with ctx.Pool(2) as pool:
        halves = np.array_split(G, 2)
        pool.map(_worker_half, halves)  # warm the workers' JIT
        rows.append(
            (
                "2 processes x numba series (multiprocessing fork pool)",
                best_of(lambda: pool.map(_worker_half, halves)),
            )
        )
    print(
        f"\none swarm evaluation ({settings.particles} episodes of {ref.size} samples), "
        f"best of {swarms}; x{settings.iterations} = a whole PSO:"
    )
    for name, t in rows:
        print(
            f"  {name:58s} {t * 1e3:8.1f} ms   x{settings.iterations}: "
            f"{t * settings.iterations:6.1f} s"
        )


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--iterations", type=int, default=250)
    ap.add_argument("--particles", type=int, default=30)
    ap.add_argument(
        "--friction",
        choices=("stick", "slide"),
        default=None,
        help="override the scenario's friction model (default: S4's, stick)",
    )
    ap.add_argument(
        "--substeps",
        type=int,
        default=None,
        help="override the plant's sub-steps (default: its default for the friction model)",
    )
    ap.add_argument(
        "--scalar-episodes",
        type=int,
        default=3,
        help="episodes of the scalar loop to time before extrapolating",
    )
    ap.add_argument("--repeat", type=int, default=1, help="PSO runs; the best is compared")
    ap.add_argument("--no-prune", action="store_true", help="PSO without the early exit")
    ap.add_argument("--compare", action="store_true", help="also time the other loop shapes")
    ap.add_argument("--markdown", help="put this run's output into FILE's pso_speed.py block")
    return ap


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if args.markdown:
        tee = sys.stdout = Tee(sys.stdout)

    sc, settings, base, ref = setup(args)
    if args.no_prune:
        settings = settings.replace(prune=False)
    n_ep = settings.iterations * settings.particles
    print(f"machine: {machine()}; load average {load()}")
    print(
        f"PSO: {settings.iterations} x {settings.particles} = {n_ep} episodes of "
        f"{ref.size} samples ({ref.size * sc.sample_time:g} s), plant friction "
        f"{sc.plant.friction}, {sc.plant.effective_substeps} sub-steps per sample, "
        f"pruning {'on' if settings.prune else 'off'}"
    )

    t0 = time.perf_counter()
    tuning.tune(sc.plant, base, ref, settings.replace(iterations=1, particles=2), progress=False)
    print(f"JIT warm-up (compile or load the cache): {time.perf_counter() - t0:.2f} s")
    print(f"numba threading layer {threading_layer()}, {get_num_threads()} threads")

    runs = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = tuning.tune(sc.plant, base, ref, settings, progress=True)
        runs.append((time.perf_counter() - t0, res))
    t_pso, res = min(runs, key=lambda r: r[0])
    share = res.info["samples"] / (n_ep * ref.size)
    print(
        f"batch PSO: {t_pso:.2f} s wall (runs: {', '.join(f'{r[0]:.2f}' for r in runs)}); "
        f"best beta = ({', '.join(f'{b:.4f}' for b in res.best)}), "
        f"W = {math.degrees(res.best_fitness):.6g} deg*s^2; "
        f"{share:.1%} of the samples simulated (early exit)"
    )

    k = max(1, args.scalar_episodes)
    cfgs = [
        base.replace(**dict(zip(settings.parameters, x, strict=True))) for x in res.positions[0][:k]
    ]  # the first swarm: typical episodes
    t0 = time.perf_counter()
    for cfg in cfgs:
        scalar_episode(sc.plant, cfg, ref)
    per_ep = (time.perf_counter() - t0) / k
    t_scalar = per_ep * n_ep
    print(
        f"scalar loop: {per_ep:.3f} s per episode (timed {k} episodes, EXTRAPOLATED to "
        f"{n_ep}): {t_scalar:.0f} s = {t_scalar / 60:.1f} min"
    )
    ratio = t_scalar / t_pso
    print(f"ratio scalar / batch: {ratio:.0f}x")
    ok_t, ok_r = t_pso <= GOAL_SECONDS, ratio >= GOAL_RATIO
    print(
        f"goals: PSO <= {GOAL_SECONDS:g} s: {'met' if ok_t else 'MISSED'} ({t_pso:.2f} s); "
        f"ratio >= {GOAL_RATIO:g}x: {'met' if ok_r else 'MISSED'} ({ratio:.0f}x)"
    )
    if args.compare:
        compare(sc, settings, base, ref)
    print(f"load average after: {load()}")
    if args.markdown:
        _write_block(args.markdown, tee, argv)
    return 0


def _write_block(path: str, tee, argv) -> None:
    """This run's output into ``path``'s pso_speed.py block, with the arguments it ran
    with (but --markdown)."""
    sys.stdout = tee.out
    argv = list(sys.argv[1:] if argv is None else argv)
    i = argv.index("--markdown") if "--markdown" in argv else None
    shown = argv[:i] + argv[i + 2 :] if i is not None else argv
    write_markdown(path, "".join(tee.parts), shown)
    print(f"wrote the figures into {path}")


if __name__ == "__main__":
    sys.exit(main())
