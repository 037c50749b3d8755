"""Robust tuning against nominal tuning on S4: wall time, and worst ITAE on fresh plants.

    .venv/bin/python benchmarks/robust_speed.py                  # paper budget, 16 variations
    .venv/bin/python benchmarks/robust_speed.py --iterations 60  # a smaller budget
    .venv/bin/python benchmarks/robust_speed.py --json robust.json
    .venv/bin/python benchmarks/robust_speed.py --local-cluster 2  # also on a Dask cluster
    .venv/bin/python benchmarks/robust_speed.py --dask tcp://host:8786

One invocation runs, with the same settings (S4_robust's [pso]: NTSM-ADRC, the three
ESO gains, 250 iterations x 30 particles, 5 s episodes, seed 1, +-9 V, stick friction):

1. nominal tuning, :func:`tuning.tune` on S4's plant (as the report does);
2. robust tuning, :func:`robust.tune_scenario` over the first ``--samples`` variations
   of S4_robust's [spread] (seed 7), each candidate scored by its worst ITAE;
3. the check: both tuned gain sets on ``--check`` fresh variations (check_seed 1007,
   none of them a tuning variation), and on the nominal plant.

Both tunings are timed after the kernels are compiled (a tiny run of each first), the
best of ``--repeat`` interleaved runs; the CPU time of the process's threads is printed
too (less sensitive than the wall time to other jobs on the cores). The goals (issue
16): robust over 16 variations <= 18x the nominal tuning's wall time on 2 cores; the
robust gains' worst ITAE on the fresh set below the nominal gains' worst. The machine
is shared: the load average is printed before and after.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings

import numpy as np

from pso_tuner import distribute, robust, scenario, tuning

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pso_speed import load, machine  # noqa: E402

GOAL_RATIO = 18.0
DEG = 180.0 / math.pi  # rad s^2 -> deg s^2, the report's unit


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="S4_robust")
    ap.add_argument("--iterations", type=int, default=None, help="default: the scenario's")
    ap.add_argument("--particles", type=int, default=None, help="default: the scenario's")
    ap.add_argument("--samples", type=int, default=None, help="tuning variations")
    ap.add_argument("--check", type=int, default=None, help="fresh variations")
    ap.add_argument("--seed", type=int, default=None, help="PSO seed (default: scenario's)")
    ap.add_argument("--repeat", type=int, default=1, help="best of N timings of each")
    ap.add_argument("--json", default=None, help="write the figures to this file")
    ap.add_argument("--dask", default=None, help="also tune on this Dask scheduler")
    ap.add_argument(
        "--local-cluster",
        type=int,
        default=0,
        metavar="N",
        help="also tune on a LocalCluster of N worker processes (1 thread each)",
    )
    return ap.parse_args(argv)


def stats(scores: np.ndarray) -> dict:
    """Summary of per-variation ITAE (deg s^2)."""
    d = scores * DEG
    return {"worst": float(d.max()), "mean": float(d.mean()), "median": float(np.median(d)),
            "best": float(d.min())}  # fmt: skip


def timed(fn):
    """(result, wall s, CPU s of this process's threads)."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def best_of(repeat: int, *fns):
    """Run the ``fns`` in turn ``repeat`` times (interleaved, so a burst of load on
    the shared machine hits both alike); each one's result and least wall and CPU time."""
    runs = [[timed(fn) for fn in fns] for _ in range(repeat)]
    return [
        (runs[0][j][0], min(r[j][1] for r in runs), min(r[j][2] for r in runs))
        for j in range(len(fns))
    ]


def on_cluster(args, sc, settings, expected) -> dict:
    """Robust tuning again on a Dask cluster: its wall time, and whether it is the same run."""
    cluster = None
    if args.local_cluster:
        from dask.distributed import LocalCluster

        cluster = LocalCluster(
            n_workers=args.local_cluster,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
        )
    address = cluster.scheduler_address if cluster else args.dask
    try:
        with distribute.DaskCluster(address) as be:
            workers = len(be.client.nthreads())
            # the workers load the kernels and the variations once, untimed
            robust.tune_scenario(sc, settings.replace(iterations=1), samples=expected.info[
                "variations"], progress=False, backend=be)  # fmt: skip
            res, wall, _ = timed(
                lambda: robust.tune_scenario(
                    sc, settings, samples=expected.info["variations"], progress=False, backend=be
                )
            )
    finally:
        if cluster is not None:
            cluster.close()
    same = bool(np.array_equal(res.fitness, expected.fitness))
    return {"address": "LocalCluster" if cluster else address, "workers": workers,
            "wall_s": wall, "identical": same}  # fmt: skip


def main(argv=None) -> int:
    args = parse(argv)
    warnings.simplefilter("ignore", RuntimeWarning)  # the small-signal note: printed below
    sc = scenario.load(args.scenario)
    s = sc.pso
    s = s.replace(
        iterations=args.iterations or s.iterations,
        particles=args.particles or s.particles,
        seed=s.seed if args.seed is None else args.seed,
    )
    V = args.samples or sc.spread.samples
    n_check = args.check or sc.spread.check_samples
    base = sc.candidate(sc.pso_tune).controller
    ref = sc.reference.series(sc.n_samples(sc.pso_duration), sc.sample_time)
    print(f"machine: {machine()}; load average before: {load()}")
    print(f"scenario {sc.id}: {s.iterations} iterations x {s.particles} particles, "
          f"{sc.pso_duration:g} s episodes, seed {s.seed}; {V} tuning variations "
          f"(seed {sc.spread.seed}), {n_check} fresh (seed {sc.spread.check_seed}); "
          f"aggregate {sc.robust.aggregate}, screening {sc.robust.screening}")  # fmt: skip

    tiny = s.replace(iterations=2, particles=2)
    tuning.tune(sc.plant, base, ref, tiny, progress=False)  # compile / load the kernels
    robust.tune_scenario(sc, tiny, samples=2, progress=False)
    (nominal, t_nom, c_nom), (rob, t_rob, c_rob) = best_of(
        args.repeat,
        lambda: tuning.tune(sc.plant, base, ref, s, progress=False),
        lambda: robust.tune_scenario(sc, s, samples=V, progress=False),
    )
    ratio = t_rob / t_nom
    print(
        f"\nnominal tuning: {t_nom:7.2f} s  ({nominal.info['simulated']} episodes, "
        f"{nominal.info['samples'] / nominal.info['samples_full']:.0%} of their samples)"
    )
    print(f"robust tuning:  {t_rob:7.2f} s  ({rob.info['simulated']} episodes, "
          f"{rob.info['samples'] / rob.info['samples_full']:.0%} of their samples; "
          f"{rob.info['cut']} of {rob.info['candidates']} candidates cut after "
          f"their hardest variations)")  # fmt: skip
    print(f"CPU time (both cores' threads): nominal {c_nom:.2f} s, robust {c_rob:.2f} s, "
          f"ratio {c_rob / c_nom:.2f}x; wall times are the best of {args.repeat}")  # fmt: skip
    ok_time = ratio <= GOAL_RATIO
    print(f"ratio robust/nominal: {ratio:.2f}x for {V} variations "
          f"(goal <= {GOAL_RATIO:g}x: {'met' if ok_time else 'NOT met'})")  # fmt: skip

    rows, ok_worst = _fresh_table(sc, nominal, rob, V, n_check, ref)

    cluster = None
    if args.dask or args.local_cluster:
        cluster = on_cluster(args, sc, s, rob)
        print(f"\nrobust tuning on {cluster['address']} ({cluster['workers']} workers): "
              f"{cluster['wall_s']:.2f} s, "
              f"{'identical to' if cluster['identical'] else 'DIFFERENT from'} "
              "the in-process run")  # fmt: skip
    print(f"\nload average after: {load()}")
    if args.json:
        _write_json(
            args,
            sc,
            s,
            V,
            n_check,
            (t_nom, t_rob, ratio, c_nom, c_rob),
            (ok_time, ok_worst),
            rows,
            cluster,
        )
    return 0 if ok_time and ok_worst and (cluster is None or cluster["identical"]) else 1


def _fresh_table(sc, nominal, rob, V: int, n_check: int, ref) -> tuple[dict, bool]:
    """Both gains on the tuning variations and on ``n_check`` fresh ones, printed as a
    table: (the rows, whether the robust gains' worst fresh score beats the nominal's)."""
    rows = {}
    for name, res in (("nominal", nominal), ("robust", rob)):
        g = res.info["gains"]
        fresh = robust.check_scenario(sc, g, samples=n_check)
        tuned_on = robust.evaluate(g, sc.spread.variations(sc.plant, V), ref)
        rows[name] = {
            "beta": [float(x) for x in res.best],
            "observer_stable": bool(res.info["observer_stable"]),
            "tuning_fitness_deg_s2": float(res.best_fitness * DEG),
            "nominal_plant_deg_s2": float(robust.evaluate(g, [sc.plant], ref)[0] * DEG),
            "tuning_variations": stats(tuned_on),
            "fresh_variations": stats(fresh),
            "fresh_scores_deg_s2": (fresh * DEG).tolist(),
        }
    nf, rf = (np.array(rows[k]["fresh_scores_deg_s2"]) for k in ("nominal", "robust"))
    print(f"\nITAE (deg s^2) over {n_check} fresh variations, {sc.pso_duration:g} s episodes:")
    print(f"{'gains':8} {'beta1':>8} {'beta2':>9} {'beta3':>9} {'ESO':>8} {'nominal':>9} "
          f"{'worst':>9} {'mean':>9} {'median':>9} {'16 worst':>9}")  # fmt: skip
    for name, r in rows.items():
        b, f = r["beta"], r["fresh_variations"]
        print(f"{name:8} {b[0]:8.2f} {b[1]:9.2f} {b[2]:9.1f} "
              f"{'stable' if r['observer_stable'] else 'unstable':>8} "
              f"{r['nominal_plant_deg_s2']:9.5f} {f['worst']:9.5f} {f['mean']:9.5f} "
              f"{f['median']:9.5f} {r['tuning_variations']['worst']:9.5f}")  # fmt: skip
    ok_worst = (
        rows["robust"]["fresh_variations"]["worst"] < rows["nominal"]["fresh_variations"]["worst"]
    )
    print(f"robust gains better on {int(np.sum(rf < nf))} of {n_check} fresh variations; "
          f"worst {rows['robust']['fresh_variations']['worst']:.5f} vs "
          f"{rows['nominal']['fresh_variations']['worst']:.5f} deg s^2 "
          f"(goal robust < nominal: {'met' if ok_worst else 'NOT met'})")  # fmt: skip
    return rows, ok_worst


def _write_json(args, sc, s, V, n_check, times, met, rows, cluster) -> None:
    t_nom, t_rob, ratio, c_nom, c_rob = times
    ok_time, ok_worst = met
    out = {
        "scenario": sc.id, "iterations": s.iterations, "particles": s.particles,
        "seed": s.seed, "variations": V, "check_variations": n_check,
        "spread_seed": sc.spread.seed, "check_seed": sc.spread.check_seed,
        "machine": machine(), "load_after": load(),
        "nominal_wall_s": t_nom, "robust_wall_s": t_rob, "ratio": ratio,
        "nominal_cpu_s": c_nom, "robust_cpu_s": c_rob, "repeat": args.repeat,
        "goal_ratio": GOAL_RATIO, "ratio_met": ok_time, "worst_met": ok_worst,
        "gains": rows, "cluster": cluster,
    }  # fmt: skip
    with open(args.json, "w", encoding="utf-8") as f:
        json.dump(out, f, indent=1)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    sys.exit(main())
