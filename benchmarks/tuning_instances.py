"""How reliably each tuning method finds the best gains over many plants, not one.

    .venv/bin/python benchmarks/tuning_instances.py                 # every instance, 3 seeds
    .venv/bin/python benchmarks/tuning_instances.py --search        # best-known search first
    .venv/bin/python benchmarks/tuning_instances.py --quick         # 4 instances, 1 seed

The practice of optimiser benchmarks (COCO/BBOB): success against a target over many
problem instances at a stated budget. An instance is a plant drawn within +-50 % of
Table 1 (every coefficient of model.md's table but U0 and N by its own factor in
[0.5, 1.5], fs redrawn until it is at least fc, a plant whose driver cannot break the
shaft away refused), S4's episode (5 s of the 0.4 deg step, +-9 V, stick friction) and
one law:

- ``ntsm``: S4's NTSM-ADRC candidate, beta1..beta3 in S4's box, on 20 plants in both
  ``model_units`` (40 instances);
- ``nlsef``: S4's conventional ADRC (NLSEF), kp, kd and beta1..beta3 on 10 plants (five
  in each model unit).

The objective is the tuner's default: ITAE with the observer screening model.md asks
for (``screen = True``: a linear ESO failing Routh-Hurwitz scores worst; S4's ESO is
the nonlinear one, whose small-signal test only counts). Every method runs 3 seeds per
instance at its budget; a wrapper counts every candidate the method starts, pruned or
not, and the run is refused if it exceeds the budget.

Each instance's best-known point is the minimum over every run ever made on it, kept in
``benchmarks/tuning_instances/best_known.json`` with how it was found, and replaced
when a run beats it. ``--search`` first makes sure each instance's runs total at least
10x the default budget (250 x 30): where the cached runs (every method, seed and
version, the benchmark's own 3 seeds of 1x + 1x + 2x included) total less, it runs DE,
the portfolio, PSO and DE again at 5x each, on seeds no benchmark run uses, until they
do; the report prints the fewest and most default budgets an instance had. Every
run's outcome is cached in ``runs.jsonl`` next to it (keyed by instance, method, seed,
budget and the method's version), so an interrupted benchmark resumes and a rerun
prints from the cache. Printed per method: the share of (instance, seed) runs within
10 % of the best known, the median and worst ratio to it, and the wall time (median and
total, with the machine shared: compare methods of one invocation).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pso_tuner import optimizers, scenario, tuning

HERE = Path(__file__).resolve().parent / "tuning_instances"
BEST = HERE / "best_known.json"
RUNS = HERE / "runs.jsonl"
WITHIN = 0.10  # "within 10 % of the best known"
DEFAULT = (250, 30)  # today's budget: iterations x particles
#: the coefficients of Table 1 an instance draws (U0 is the scenario's limit, N a count)
TABLE1 = ("ra", "kT", "kv", "ke", "J", "fc", "fs", "omega_s", "ripple_amplitude")
SPREAD = 0.5
NTSM_PLANTS, NLSEF_PLANTS = 20, 10
#: the NLSEF instances' box: kp, kd (model angle unit), then S4's ESO box
NLSEF_BOX = (("kp", "kd", "beta1", "beta2", "beta3"),
             (1.0, 0.1, 1.0, 1.0, 1.0), (500.0, 100.0, 200.0, 5000.0, 20000.0))  # fmt: skip
#: method name -> (optimizers method, budget factor of DEFAULT's iterations)
METHODS = {"portfolio": ("portfolio", 2), "pso": ("pso", 1), "de": ("de", 1)}
#: a method's version in the cache key: bumped when its code changes what it finds
VERSION = {"portfolio": "5", "pso": "1", "de": "1"}
#: the best-known search: (method, budget factor, seed), seeds no benchmark run uses,
#: run in turn until an instance's runs total SEARCHED x the default budget
SEARCH = (("de", 5, 1000), ("portfolio", 5, 1001), ("pso", 5, 1002), ("de", 5, 1003))
SEARCHED = 10


@dataclass(frozen=True)
class Instance:
    key: str
    law: str
    model_units: str
    plant_index: int
    factors: dict


def plant_factors(index: int) -> dict:
    """Plant ``index``'s factors on Table 1 (its own seeded generator)."""
    from theodolite_plant.config import PlantConfig

    nominal = PlantConfig()
    rng = np.random.default_rng(np.random.SeedSequence(2026, spawn_key=(index,)))
    while True:
        f = {name: float(rng.uniform(1 - SPREAD, 1 + SPREAD)) for name in TABLE1}
        fc, fs = nominal.fc * f["fc"], nominal.fs * f["fs"]
        torque = nominal.kT * f["kT"] / (nominal.ra * f["ra"]) * 9.0  # N*m at +-9 V
        if fs >= fc and torque > 1.1 * (fs + nominal.ripple_amplitude * f["ripple_amplitude"]):
            return f


def instances() -> list[Instance]:
    """Every instance, interleaved (two NTSM plants, then an NLSEF one, ...) so that a
    benchmark stopped part way has covered each kind alike."""
    ntsm, nlsef = [], []
    for i in range(NTSM_PLANTS):
        f = plant_factors(i)
        for units in ("paper", "si"):
            ntsm.append(Instance(f"ntsm-{units}-p{i:02d}", "ntsm", units, i, f))
    for j in range(NLSEF_PLANTS):
        i = NTSM_PLANTS + j
        units = ("paper", "si")[j % 2]
        nlsef.append(Instance(f"nlsef-{units}-p{i:02d}", "nlsef", units, i, plant_factors(i)))
    out = []
    while ntsm or nlsef:
        out += ntsm[:4] + nlsef[:1]
        ntsm, nlsef = ntsm[4:], nlsef[1:]
    return out


def problem(inst: Instance):
    """(plant, base controller, reference, settings) of an instance."""
    sc = scenario.load("S4").variant(model_units=inst.model_units)
    plant = sc.plant.replace(**{k: getattr(sc.plant, k) * v for k, v in inst.factors.items()})
    key = "proposed" if inst.law == "ntsm" else "conventional"
    base = sc.candidate(key).controller
    ref = sc.reference.series(sc.n_samples(sc.pso_duration), sc.sample_time)
    s = sc.pso.replace(seed=0)
    if inst.law == "nlsef":
        names, lo, hi = NLSEF_BOX
        s = s.replace(parameters=names, lower=lo, upper=hi)
    return plant, base, ref, s


def run_one(inst: Instance, method: str, factor: int, seed: int) -> dict:
    """One tuning run; every candidate the method starts is counted."""
    plant, base, ref, s = problem(inst)
    s = s.replace(method=method, seed=seed, iterations=DEFAULT[0] * factor, particles=DEFAULT[1])
    started = 0
    real = optimizers.METHODS[method]

    def counting(fitness, settings, progress, desc, **kw):
        def counted(pos, bound=None):
            nonlocal started
            started += len(pos)
            return fitness(pos, bound)

        return real(counted, settings, progress, desc, **kw)

    optimizers.METHODS[method] = counting
    try:
        t0 = time.perf_counter()
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = tuning.tune(plant, base, ref, s, progress=False, initial_angle=0.0)
        wall = time.perf_counter() - t0
    finally:
        optimizers.METHODS[method] = real
    if started > s.budget:
        raise RuntimeError(f"{method} started {started} candidates on a budget of {s.budget}")
    return {
        "instance": inst.key,
        "method": method,
        "seed": seed,
        "budget": s.budget,
        "started": started,
        "best": float(res.best_fitness),
        "x": [float(v) for v in res.best],
        "wall_s": wall,
        "agreed": res.info.get("agreed"),
        "version": VERSION[method],
    }


def read_runs() -> dict:
    """The cached runs: (instance, method, seed, budget) -> run."""
    out = {}
    if RUNS.exists():
        for line in RUNS.read_text(encoding="utf-8").splitlines():
            if line.strip():
                r = json.loads(line)
                out[(r["instance"], r["method"], r["seed"], r["budget"], r["version"])] = r
    return out


def read_best() -> dict:
    return json.loads(BEST.read_text(encoding="utf-8")) if BEST.exists() else {}


def offer(best: dict, r: dict, how: str) -> bool:
    """Keep ``r`` as its instance's best known if it beats it; True if it did."""
    old = best.get(r["instance"])
    if old is not None and not r["best"] < old["best"]:
        return False
    best[r["instance"]] = {"best": r["best"], "x": r["x"], "found_by": how}
    return True


def write_best(best: dict) -> None:
    tmp = BEST.with_suffix(".tmp")
    tmp.write_text(json.dumps(dict(sorted(best.items())), indent=1) + "\n", encoding="utf-8")
    tmp.replace(BEST)


def cached_run(runs: dict, best: dict, inst, method, factor, seed, log) -> dict:
    """The run from the cache, or made now (appended to the cache, offered as best)."""
    key = (inst.key, method, seed, DEFAULT[0] * factor * DEFAULT[1], VERSION[method])
    if key not in runs:
        r = run_one(inst, method, factor, seed)
        runs[key] = r
        with RUNS.open("a", encoding="utf-8") as f:
            f.write(json.dumps(r) + "\n")
        log(f"{inst.key} {method} x{factor} seed {seed}: {r['best']:.4g} in {r['wall_s']:.1f} s")
    r = runs[key]
    if offer(best, r, how_found(r)):
        write_best(best)
    return r


def how_found(r: dict) -> str:
    factor = r["budget"] / (DEFAULT[0] * DEFAULT[1])
    return (f"{r['method']} (version {r['version']}) at {factor:g}x the default budget "
            f"({r['budget']} candidates), seed {r['seed']}")  # fmt: skip


def searched(runs: dict, key: str) -> float:
    """The candidates every cached run on instance ``key`` started (any method, seed or
    version), in default budgets: how hard its best known was looked for."""
    return sum(r["started"] for r in runs.values() if r["instance"] == key) / (
        DEFAULT[0] * DEFAULT[1]
    )


def search(insts, runs, best, log) -> None:
    """Each instance's best-known search: SEARCH's runs in turn until the runs made on
    it total SEARCHED x the default budget (the benchmark's own 3 seeds count)."""
    for n, inst in enumerate(insts):
        for method, factor, seed in SEARCH:
            if searched(runs, inst.key) >= SEARCHED:
                break
            cached_run(runs, best, inst, method, factor, seed, log)
        log(f"search {n + 1}/{len(insts)} {inst.key}: best known {best[inst.key]['best']:.4g} "
            f"from {searched(runs, inst.key):.0f}x the default budget")  # fmt: skip


def table(insts, runs, best, methods, seeds) -> list[str]:
    rows = [f"{'method':<10} {'budget':>12} {'runs':>5} {'within 10%':>11} "
            f"{'median':>8} {'worst':>9} {'wall med':>9} {'wall sum':>9}"]  # fmt: skip
    for name in methods:
        method, factor = METHODS[name]
        budget = DEFAULT[0] * factor * DEFAULT[1]
        got = [
            runs.get((i.key, method, seed, budget, VERSION[method]))
            for i in insts
            for seed in seeds
        ]
        got = [r for r in got if r is not None]
        if not got:
            continue
        ratio = [r["best"] / best[r["instance"]]["best"] for r in got]
        within = sum(q <= 1 + WITHIN for q in ratio)
        wall = [r["wall_s"] for r in got]
        rows.append(
            f"{name:<10} {f'{DEFAULT[0] * factor} x {DEFAULT[1]}':>12} {len(got):>5} "
            f"{within / len(got):>10.1%} {statistics.median(ratio):>8.3f} {max(ratio):>9.3g} "
            f"{statistics.median(wall):>8.1f}s {sum(wall):>8.0f}s"
        )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--search", action="store_true", help="the best-known search first")
    ap.add_argument("--quick", action="store_true", help="4 instances, 1 seed")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    ap.add_argument("--only", default="", help="instances whose key contains this")
    ap.add_argument("--report", action="store_true", help="print from the cache, run nothing")
    args = ap.parse_args(argv)
    HERE.mkdir(exist_ok=True)
    insts = [i for i in instances() if args.only in i.key]
    seeds = range(1 if args.quick else args.seeds)
    if args.quick:
        insts = insts[:2] + insts[-2:]
    runs, best = read_runs(), read_best()
    if any([offer(best, r, how_found(r)) for r in runs.values()]):  # every run ever made
        write_best(best)
    t0 = time.perf_counter()

    def log(text):
        print(f"[{time.perf_counter() - t0:7.0f} s] {text}", file=sys.stderr, flush=True)

    if not args.report:
        if args.search:
            search(insts, runs, best, log)
        for seed in seeds:  # a seed over every instance first: a partial run says most
            for n, inst in enumerate(insts):
                for name in args.methods:
                    method, factor = METHODS[name]
                    cached_run(runs, best, inst, method, factor, seed, log)
                log(f"seed {seed}: {n + 1}/{len(insts)} instances")
    missing = [i.key for i in insts if i.key not in best]
    insts = [i for i in insts if i.key in best]
    print(f"{len(insts)} instances ({len(missing)} without a run), seeds {list(seeds)}, "
          f"objective: ITAE, screened (model.md's rule); {os.cpu_count()} CPUs shared")  # fmt: skip
    print("\n".join(table(insts, runs, best, args.methods, seeds)))
    looked = [searched(runs, i.key) for i in insts]
    if looked:
        print(f"best known: the minimum of runs totalling {min(looked):.0f}x (fewest) to "
              f"{max(looked):.0f}x the default budget per instance")  # fmt: skip
    found = [best[i.key]["found_by"].split(" ")[0] for i in insts]
    print("best known found by: " + ", ".join(f"{m} {found.count(m)}" for m in sorted(set(found))))
    for kind in ("ntsm-paper", "ntsm-si", "nlsef"):
        some = [i for i in insts if i.key.startswith(kind)]
        if some and len(some) < len(insts):
            print(f"\n{kind}: {len(some)} instances")
            print("\n".join(table(some, runs, best, args.methods, seeds)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
