"""Commissioning on recordings of known plants: do the gains hold on the true plant?

    .venv/bin/python benchmarks/commission_accuracy.py                      # 5 recordings
    .venv/bin/python benchmarks/commission_accuracy.py --recordings 2 --budget 600 --law nlsef

Each recording is one of :func:`pso_tuner.identify_corpus.corpus` (seed 2026): a plant
drawn within +-50 % of Table 1, recorded by an experiment of another design than the
project's profile (PD position loop, PI velocity loop, open-loop pulses, ADRC tracking)
with an integrator of its own, written by rosbags with only the encoder and one voltage
topic. ``theodolite-commission`` runs on it as a user would run it (a process of its
own, the live confirmation included; the bag carries no model units, so they are
given), and is timed as a whole.

Its tuned gains then run on the *true* plant (the batch simulator, the scenario's
episode): ITAE_true. The anchor is the best of ``--anchor-seeds`` seeds (1..5) of the
same tuning (law, scenario, strategy, budget) handed the true plant itself, with no
spread. With ``--seeds K`` the commissioning runs K seeds (1..K) of budget / K each and
keeps the best over its spread, and each anchor run has budget / K: the same runs, one
handed the recording, the other the truth. The goal is ITAE_true <= 1.10 x the
anchor's in every recording, and the margin requirement (NLSEF: gain margin >= 6 dB,
phase margin >= 30 deg at one sample of delay) holding on the true plant. The load
average is printed at start and end: the commissioning's wall time is measured on a
machine others share.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pso_tuner import commission as cm
from pso_tuner import robust, scenario
from pso_tuner.identify_corpus import corpus, simulate, write_bag
from pso_tuner.spread import Spread, SpreadEntry

BIN = Path(sys.executable).parent
GOAL_RATIO, GOAL_MINUTES = 1.10, 10.0


def commission(case, bag: Path, out: Path, args) -> tuple[dict, float]:
    cmd = [str(BIN / "theodolite-commission"), str(bag), "-o", str(out), "--quiet"]
    cmd += ["--model-units", case.plant.model_units, "--law", args.law]
    if args.budget:
        cmd += ["--budget", str(args.budget)]
    if args.method:
        cmd += ["--method", args.method]
    if args.seeds > 1:
        cmd += ["--seeds", str(args.seeds)]
    t0 = time.monotonic()
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=7200)
    wall = time.monotonic() - t0
    if res.returncode != 0:
        return {"error": (res.stderr.strip().splitlines() or ["?"])[-1]}, wall
    return json.loads((out / "commission.json").read_text()), wall


def true_problem(case, args):
    """The scenario's tuning problem on the true plant (as the commissioning builds it)."""
    sc = scenario.load("S4").variant(model_units=case.plant.model_units)
    true = case.plant.replace(friction=sc.plant.friction, U0=sc.plant.U0)
    key = next(c.key for c in sc.candidates if c.controller.law == args.law)
    s = sc.pso
    if args.law == "nlsef":
        names, lo, hi = cm.NLSEF_BOX
        s = s.replace(parameters=names, lower=lo, upper=hi)
        s = s.replace(min_gain_margin_db=6.0, min_phase_margin_deg=30.0, margin_delay=1)
    if args.method:
        s = s.replace(method=args.method)
    total = args.budget or s.budget
    s = s.replace(iterations=max(1, -(-total // (s.particles * args.seeds))))
    ref = sc.reference.series(sc.n_samples(sc.pso_duration), sc.sample_time)
    return true, sc.candidate(key).controller, s, ref


def anchor(true, base, s, ref, seeds: int) -> tuple[float, list[float], float]:
    """Best ITAE on the true plant over ``seeds`` seeds of the tuning handed it."""
    scores, t0 = [], time.monotonic()
    for seed in range(1, seeds + 1):
        res = robust.robust_tune([true], base, ref, s.replace(seed=seed), progress=False)
        cfg = base.replace(**res.best_values())
        scores.append(float(robust.evaluate(cfg, [true], ref)[0]))
    return min(scores), scores, time.monotonic() - t0


def spread_of(summary: dict) -> Spread:
    """The commissioning's spread, from its commission.json."""
    sp = summary["spread"]
    entries = [
        SpreadEntry(
            e["name"],
            tuple(e["fields"]),
            e["dist"],
            e["relative"],
            float(e["low"]),
            float(e["high"]),
            e["mean"],
            float(e["sd"]),
        )  # fmt: skip
        for e in sp["entries"]
    ]
    return Spread(tuple(entries), sp["samples"], sp["seed"], sp["check_samples"],
                  sp["check_seed"], include_nominal=True)  # fmt: skip


def robust_anchor(true, base, s, ref, spread: Spread, seeds: int) -> tuple[float, list[float]]:
    """Best ITAE on the true plant over ``seeds`` seeds of the commissioning's own robust
    tuning, its spread drawn around the true plant instead of the fitted one."""
    scores = []
    for seed in range(1, seeds + 1):
        res = robust.robust_tune(true, base, ref, s.replace(seed=seed), spread, progress=False)
        cfg = base.replace(**res.best_values())
        scores.append(float(robust.evaluate(cfg, [true], ref)[0]))
    return min(scores), scores


def one(case, tmp: Path, args) -> dict:
    bag = tmp / f"bag-{case.name}"
    write_bag(simulate(case), case, bag)
    summary, wall = commission(case, bag, tmp / f"out-{case.name}", args)
    row = {"name": case.name, "wall": wall}
    if "error" in summary:
        row["error"] = summary["error"]
        return row
    true, base, s, ref = true_problem(case, args)
    cfg = base.replace(**summary["tune"]["tuned"])
    row["itae_true"] = float(robust.evaluate(cfg, [true], ref)[0])
    row["itae_fitted"] = summary["check"]["after"]["itae_fitted"]
    row["live"] = summary["live"]["relative_difference"] if summary["live"] else None
    if args.law == "nlsef":
        fig = cm.margin_figures(true, cfg, 1)
        row["margins_true"] = (fig["gain_margin_db"], fig["phase_margin_deg"])
        row["margins_met"] = bool(cm.meets(fig, cm.MarginRequirement(6.0, 30.0, 1)))
    row["anchor"], row["anchor_seeds"], row["anchor_wall"] = anchor(
        true, base, s, ref, args.anchor_seeds
    )
    row["ratio"] = row["itae_true"] / row["anchor"]
    row["tuned"] = summary["tune"]["tuned"]
    row["seed_scores"] = summary["tune"].get("seed_scores")
    if args.robust_anchor:
        spread = spread_of(summary)
        row["anchor_robust"], row["anchor_robust_seeds"] = robust_anchor(
            true, base, s, ref, spread, args.anchor_seeds
        )
        row["ratio_robust"] = row["itae_true"] / row["anchor_robust"]
    return row


def line(r: dict) -> str:
    if "error" in r:
        return f"{r['name']:22} FAILED after {r['wall']:.0f} s: {r['error']}"
    seeds = " ".join(f"{x:.4g}" for x in r["anchor_seeds"])
    text = (
        f"{r['name']:22} ITAE_true {r['itae_true']:.5g}  anchor {r['anchor']:.5g} "
        f"(seeds {seeds})  ratio {r['ratio']:.3f}  commission {r['wall']:.0f} s "
        f"(live rel. diff {r['live']:.1g})"
    )
    if "anchor_robust" in r:
        seeds = " ".join(f"{x:.4g}" for x in r["anchor_robust_seeds"])
        text += f"\n{'':22} robust anchor {r['anchor_robust']:.5g} (seeds {seeds})  ratio "
        text += f"{r['ratio_robust']:.3f}"
    if "margins_true" in r:
        gm, pm = r["margins_true"]
        text += (
            f"  true margins {gm:.1f} dB {pm:.1f} deg {'met' if r['margins_met'] else 'NOT MET'}"
        )
    return text


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--recordings", type=int, default=5)
    ap.add_argument("--corpus-seed", type=int, default=2026)
    ap.add_argument("--law", choices=cm.LAWS, default="ntsm")
    ap.add_argument("--budget", type=int, help="candidates (default: the scenario's 7500)")
    ap.add_argument("--method", help="default: the scenario's (portfolio)")
    ap.add_argument("--anchor-seeds", type=int, default=5)
    ap.add_argument(
        "--seeds",
        type=int,
        default=1,
        help="the commissioning's runs sharing its budget (each run's budget: the anchor's)",
    )
    ap.add_argument("--json", type=Path, help="write the rows here as they come")
    ap.add_argument(
        "--robust-anchor",
        action="store_true",
        help="also the anchor of the same robust tuning, its spread drawn around the true plant",
    )
    args = ap.parse_args()
    print(
        f"commission_accuracy: {args.recordings} recordings (corpus seed {args.corpus_seed}), "
        f"law {args.law}, budget {args.budget or 'default'}, method {args.method or 'default'}, "
        f"commissioning seeds {args.seeds} (each run, and each anchor run, budget / seeds); "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores",
        flush=True,
    )
    rows = []
    with tempfile.TemporaryDirectory(prefix="commission-accuracy-") as tmp:
        for case in corpus(args.recordings, args.corpus_seed):
            rows.append(one(case, Path(tmp), args))
            print(line(rows[-1]), flush=True)
            if args.json:
                args.json.write_text(json.dumps(rows, indent=1))
    ok = [r for r in rows if "error" not in r]
    ratios = np.array([r["ratio"] for r in ok])
    walls = np.array([r["wall"] for r in rows])
    held = all(r.get("margins_met", True) for r in ok)
    met = len(ok) == len(rows) and bool(np.all(ratios <= GOAL_RATIO))
    print(
        f"ratio ITAE_true / anchor: worst {ratios.max() if ok else float('nan'):.3f}, median "
        f"{np.median(ratios) if ok else float('nan'):.3f} (goal <= {GOAL_RATIO:g} in every "
        f"recording: {'met' if met else 'NOT met'}); margins on the true plant: "
        f"{'held' if held else 'NOT held'}"
    )
    if args.robust_anchor and ok:
        rr = np.array([r["ratio_robust"] for r in ok])
        print(
            f"ratio ITAE_true / robust anchor: worst {rr.max():.3f}, median {np.median(rr):.3f} "
            f"({'met' if np.all(rr <= GOAL_RATIO) else 'NOT met'} at {GOAL_RATIO:g})"
        )
    judged = "the goal, <= 10 min, is at the default budget"
    if not args.budget:
        verdict = "met" if walls.max() <= GOAL_MINUTES * 60 else "NOT met"
        judged = f"goal <= {GOAL_MINUTES:g} min at the default budget: {verdict}"
    print(
        f"commissioning wall time: worst {walls.max() / 60:.1f} min, median "
        f"{np.median(walls) / 60:.1f} min ({judged}); load average now "
        f"{os.getloadavg()[0]:.1f}"
    )
    return 0 if met and held else 1


if __name__ == "__main__":
    sys.exit(main())
