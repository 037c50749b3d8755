"""How reliably each optimiser finds S4's optimum at the paper's budget.

    .venv/bin/python benchmarks/optimizer_quality.py                # 10 seeds, 250 x 30
    .venv/bin/python benchmarks/optimizer_quality.py --quick        # 3 seeds, 60 x 30
    .venv/bin/python benchmarks/optimizer_quality.py --methods pso de:strategy=rand1bin \\
        --seeds 5 --json out.json

The problem is the tuning the report and the tuner node run: scenario S4 as shipped
(paper units, stick friction, +-9 V), the "proposed" NTSM-ADRC candidate, its three
ESO gains in the scenario's box, 5 s episodes, ITAE (model.md "Tuning"). Every method
gets the paper's budget, ``iterations x particles`` = 250 x 30 = 7500 episodes.

Two objectives:

- ``plain``: the ITAE alone (``settings.screen`` has no effect on S4: its ESO is the
  nonlinear one, whose small-signal Routh-Hurwitz test only warns, model.md).
- ``screened``: the small-signal test as a constraint: a candidate failing it scores
  inf unsimulated, as a linear ESO failing Routh-Hurwitz does. The best plain points
  (beta2 near 1) fail it, so the two objectives have different optima.

For each method, objective and seed the best ITAE found is compared with the best
known for that objective: the best of every run here, of the long runs (``--long``:
the best method at ``--long-factor`` times the budget) and of known points. Printed:
median and worst best-ITAE (deg s^2; the simulator's rad s^2 times 180/pi), how many
seeds land within 1 % of the best known, and wall time. Method specs are
``name[:key=value,...]`` with the options of :func:`optimizers.minimize`, e.g.
``de:strategy=best1bin,finish_share=0`` or ``cmaes:sigma0=0.2``. ``cmaes`` is defined
here, not in the package (optimizers.py says why), and runs where ``cma`` is installed
(``pip install cma==4.5.0``, the version measured); without it the default list
leaves it out.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import platform
import statistics
import sys
import time

import numpy as np

from pso_tuner import objective, optimizers, pso, scenario, sim

DEG = 180.0 / math.pi  # rad s^2 -> deg s^2
WITHIN = 0.01  # "lands on the optimum": within 1 % of the best known
#: points known from earlier runs: the plain optimum the robust-tuning study found,
#: the report's PSO result (stick friction; it passes the small-signal test) and the
#: best plain point any run of this script found (de:strategy=best1bin,finish_share=0, seed 0)
KNOWN = ((197.66, 1.0, 10213.3), (173.6, 505.1, 15482.0), (26.946, 4.2633, 2570.4))


def cmaes(
    fitness,
    s: pso.PSOSettings,
    progress: bool,
    desc: str,
    sigma0: float = 0.3,
    space: str = "log",
) -> pso.PSOResult:
    """CMA-ES (``cma``, not a dependency of the project: ``pip install cma==4.5.0``)
    in the unit box of :class:`Budget` (``space``), ``particles``
    samples per generation.

    In unit coordinates one step size suits dimensions whose ranges differ by orders
    of magnitude; ``cma``'s bound transform
    keeps samples in [0, 1]. Its normal draws come from the run's own Generator
    (option ``randn``), not numpy's global one. When one of its stop criteria fires
    before the budget is spent, a new run starts from a random mean with ``sigma0``;
    the best over all restarts is the result. Infinite scores (screened out) are
    passed on as a finite value above the generation's worst, which CMA-ES's ranking
    treats the same.
    """
    import cma

    budget = optimizers.Budget(fitness, s, progress, desc, space)
    rng = np.random.default_rng(s.seed)
    restarts = 0
    while budget.left:
        es = cma.CMAEvolutionStrategy(
            rng.random(s.dimensions),
            sigma0,
            {
                "bounds": [0.0, 1.0],
                "popsize": s.particles,
                "randn": lambda lam, n: rng.standard_normal((lam, n)),
                "seed": math.nan,  # the draws are rng's, cma must not seed anything
                "verbose": -9,
                "verb_log": 0,
                "verb_disp": 0,
            },
        )
        while budget.left and not es.stop():
            u = np.array(es.ask())
            f = budget.evaluate(u)
            es.tell(list(u), finite_for_ranking(f).tolist())
        restarts += budget.left > 0
    return budget.result(method="cmaes", restarts=restarts, space=space)


def finite_for_ranking(f: np.ndarray) -> np.ndarray:
    """``f`` with inf replaced by one value above every finite score (1 if none)."""
    finite = f[np.isfinite(f)]
    worst = float(finite.max()) + 1.0 + abs(float(finite.max())) if finite.size else 1.0
    return np.where(np.isfinite(f), f, worst)


# measured here, not kept in the package (optimizers.py says why)
optimizers.METHODS.setdefault("cmaes", cmaes)
HAVE_CMA = importlib.util.find_spec("cma") is not None


class SmallSignalConstraint:
    """The fitness with the small-signal observer test as a constraint: a failing
    candidate scores inf and is stopped after its first sample (bound -inf)."""

    def __init__(self, fit: objective.EpisodeFitness):
        self.fit = fit

    def __call__(self, pos: np.ndarray, bound: np.ndarray | None = None) -> np.ndarray:
        rows = self.fit.gain_rows(pos)
        fails = np.array([not objective.observer_check(row)[1] for row in rows])
        b = np.full(len(pos), math.inf) if bound is None else np.array(bound, dtype=float)
        b[fails] = -math.inf
        W = self.fit(pos, b)
        W[fails] = math.inf
        return W


def problem(iterations: int, particles: int):
    """S4's tuning as the tuner node sets it up: plant, base config, reference, settings."""
    sc = scenario.load("S4")
    base = sc.candidate(sc.pso_tune).controller
    ref = sc.reference.series(sc.n_samples(sc.pso_duration), sc.sample_time)
    settings = sc.pso.replace(iterations=iterations, particles=particles)
    return sc, base, ref, settings


def make_fitness(sc, base, ref, settings, kind: str):
    """The fitness of objective ``kind`` ("plain" or "screened") over a swarm's rows."""
    batch = sim.make_batch(
        sc.plant,
        np.tile(base.gains(), (settings.particles, 1)),
        ref,
        initial_angle=sc.reference.initial,
    )
    fit = objective.EpisodeFitness(batch, settings.parameters, base, screen=settings.screen)
    return fit if kind == "plain" else SmallSignalConstraint(fit)


def parse_spec(spec: str) -> tuple[str, dict]:
    """``"de:strategy=rand1bin,recombination=0.9"`` -> ("de", {...}); numbers become
    floats."""
    name, _, rest = spec.partition(":")
    options = {}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        try:
            options[key] = float(value)
        except ValueError:
            options[key] = value
    optimizers.check_method(name)
    return name, options


def run_one(sc, base, ref, settings, objective, spec, seed, iterations=None) -> dict:
    """One seeded run; returns its best (deg s^2), position, evaluations and wall time."""
    name, options = parse_spec(spec)
    s = settings.replace(method=name, seed=seed, iterations=iterations or settings.iterations)
    fit = make_fitness(sc, base, ref, s, objective)
    calls = {"n": 0}

    def counted(pos, bound=None):
        calls["n"] += len(pos)
        return fit(pos, bound)

    t0 = time.perf_counter()
    res = optimizers.minimize(counted, s, progress=False, **options)
    wall = time.perf_counter() - t0
    if calls["n"] != s.iterations * s.particles:
        raise RuntimeError(f"{spec} spent {calls['n']} evaluations, not the budget")
    return {
        "spec": spec,
        "objective": objective,
        "seed": seed,
        "iterations": s.iterations,
        "best_deg": res.best_fitness * DEG,
        "best_x": res.best.tolist(),
        "evaluations": calls["n"],
        "wall_s": wall,
    }


def known_points(sc, base, ref, settings, objective) -> list[dict]:
    """The KNOWN points scored under ``objective`` (inf where they fail its constraint)."""
    s = settings.replace(particles=len(KNOWN))
    W = make_fitness(sc, base, ref, s, objective)(np.array(KNOWN))
    return [
        {"spec": "known", "objective": objective, "best_deg": float(w) * DEG, "best_x": list(x)}
        for x, w in zip(KNOWN, W, strict=True)
    ]


def summary(runs: list[dict], best_known: float) -> dict:
    best = [r["best_deg"] for r in runs]
    return {
        "median_deg": statistics.median(best),
        "worst_deg": max(best),
        "best_deg": min(best),
        "within_1pct": sum(b <= best_known * (1 + WITHIN) for b in best),
        "seeds": len(best),
        "median_wall_s": statistics.median(r["wall_s"] for r in runs),
        "total_wall_s": sum(r["wall_s"] for r in runs),
    }


def table(figures: dict, objectives, specs) -> str:
    lines = [
        "| objective | method | median (deg s^2) | worst | within 1 % | wall per run (median) |",
        "|---|---|---|---|---|---|",
    ]
    for obj in objectives:
        bk = figures["best_known"][obj]
        for spec in specs:
            f = figures["summary"][obj][spec]
            lines.append(
                f"| {obj} | {spec} | {f['median_deg']:.5f} ({f['median_deg'] / bk - 1:+.1%}) "
                f"| {f['worst_deg']:.5f} ({f['worst_deg'] / bk - 1:+.1%}) "
                f"| {f['within_1pct']}/{f['seeds']} | {f['median_wall_s']:.1f} s |"
            )
    return "\n".join(lines)


def load_average() -> str:
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def _long_runs(args, sc, base, ref, settings, objectives, specs, runs) -> list[dict]:
    """The known points and ``args.long`` runs of ``args.long_factor`` times the budget
    per objective (of ``args.long_method``, else the method of the lowest median)."""
    extra: list[dict] = []
    for obj in objectives:
        extra += known_points(sc, base, ref, settings, obj)
        if args.long:
            mine = [r for r in runs if r["objective"] == obj]
            by_spec = {s: statistics.median(r["best_deg"] for r in mine if r["spec"] == s)
                       for s in specs}  # fmt: skip
            spec = args.long_method or min(by_spec, key=by_spec.get)
            for seed in range(args.long):
                r = run_one(
                    sc, base, ref, settings, obj, spec, 1000 + seed,
                    iterations=args.iterations * args.long_factor,
                )  # fmt: skip
                r["spec"] = f"long {spec} x{args.long_factor}"
                extra.append(r)
                print(
                    f"  {obj:8s} {r['spec']:24s} seed {1000 + seed}: "
                    f"W = {r['best_deg']:.5f} deg s^2, {r['wall_s']:.1f} s",
                    flush=True,
                )
    return extra


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    default = ["pso", "de", "de:strategy=best1bin,finish_share=0,space=linear"]
    default += ["cmaes"] if HAVE_CMA else []
    ap.add_argument("--methods", nargs="+", default=default, help="specs (default: %(default)s)")
    ap.add_argument("--objectives", default="plain,screened")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--iterations", type=int, default=250)
    ap.add_argument("--particles", type=int, default=30)
    ap.add_argument("--quick", action="store_true", help="3 seeds of 60 x 30, no long runs")
    ap.add_argument("--long", type=int, default=2, help="long runs per objective")
    ap.add_argument("--long-method", default="", help="spec of the long runs (default: best)")
    ap.add_argument("--long-factor", type=int, default=4, help="long runs' budget multiple")
    ap.add_argument("--json", metavar="PATH", help="write every figure to PATH")
    args = ap.parse_args(argv)
    if not HAVE_CMA:
        print("cma is not installed: no cmaes row (pip install cma==4.5.0)")
    if args.quick:
        args.seeds, args.iterations, args.long = 3, 60, 0
    specs = args.methods
    objectives = [o.strip() for o in args.objectives.split(",")]
    for spec in specs:
        parse_spec(spec)
    sc, base, ref, settings = problem(args.iterations, args.particles)
    print(
        f"S4 ({sc.model_units} units, {sc.friction} friction, +-{sc.voltage_limit:g} V), "
        f"{sc.pso_duration:g} s episodes; budget {args.iterations} x {args.particles} = "
        f"{args.iterations * args.particles} evaluations; seeds 0..{args.seeds - 1}"
    )
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs; load {load_average()}")
    # compile the kernels before any run is timed
    make_fitness(sc, base, ref, settings, "plain")(np.tile(KNOWN[0], (settings.particles, 1)))

    runs: list[dict] = []
    start = time.perf_counter()
    for obj in objectives:
        for spec in specs:
            for seed in range(args.seeds):
                r = run_one(sc, base, ref, settings, obj, spec, seed)
                runs.append(r)
                x = ", ".join(f"{v:.5g}" for v in r["best_x"])
                print(
                    f"  {obj:8s} {spec:24s} seed {seed:2d}: W = {r['best_deg']:.5f} deg s^2 "
                    f"at ({x}), {r['wall_s']:.1f} s",
                    flush=True,
                )
    extra = _long_runs(args, sc, base, ref, settings, objectives, specs, runs)
    figures = {"best_known": {}, "best_known_x": {}, "summary": {}}
    for obj in objectives:
        pool = [r for r in runs + extra if r["objective"] == obj]
        top = min(pool, key=lambda r: r["best_deg"])
        figures["best_known"][obj] = top["best_deg"]
        figures["best_known_x"][obj] = top["best_x"]
        figures["summary"][obj] = {
            spec: summary([r for r in runs if r["objective"] == obj and r["spec"] == spec],
                          top["best_deg"])
            for spec in specs
        }  # fmt: skip
        x = ", ".join(f"{v:.5g}" for v in top["best_x"])
        print(f"best known, {obj}: W = {top['best_deg']:.5f} deg s^2 at ({x}) ({top['spec']})")
    print()
    print(table(figures, objectives, specs))
    print(f"\ntotal {time.perf_counter() - start:.0f} s; load after {load_average()}")
    if args.json:
        figures.update(runs=runs, extra=extra, argv=sys.argv[1:], load=load_average())
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(figures, f, indent=1)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
