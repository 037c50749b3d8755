"""``theodolite-analyze measure``: the loop's frequency response, measured on the graph.

    theodolite-analyze measure -o bags/fr                 # run it live, record, estimate
    theodolite-analyze measure -o bags/fr --amplitude 0.5 --low 5 --high 100 --lines 12
    theodolite-analyze measure --bag bags/fr              # estimate from a recording
    theodolite-analyze measure --bag axis.mcap --scenario S2 -p omega_c=20   # a foreign bag

Live, it switches the controller's excitation on (``excitation`` multisine or chirp,
its band, lines and peak voltage; the controller adds it to its output before the
limit and records it in controller_state), resets the plant so that an episode starts
with the excitation's first period, records ``--settle`` s and ``--periods`` periods and
switches the excitation off again (also on failure). In lockstep (the graph on
use_sim_time) every command answers its sample within the sample: the analysis's
delay 0. In realtime a command that arrives late slips a sample; the share of late
commands is measured from plant_truth and the prediction is drawn for delay 0, 1 and
that share.

From a bag (``--bag``; the one just recorded, or one from a real axis holding the
encoder, the commanded or applied voltage and the excitation, per sample) it
estimates P (angle over applied voltage), L, S and T with their coherence
(pso_tuner.frequency_response says how), the measured margins and crossover, and
prints them beside the analysis's prediction for the recorded plant and controller
(or ``--scenario``/``-p`` for a bag without them), and writes a Bode plot and, with
``--json``, the numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from theodolite_common.cli import doc_parser

from . import frequency_response as fr


def _amplitudes(text: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected volts, e.g. 0.05 or 1,3,6") from None
    if not values or not all(v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: amplitudes must be > 0 V")
    return values


# -- from a bag ------------------------------------------------------------------


def _by_sample(data: dict, h: float, names) -> dict:
    """The columns ``names`` indexed by sample k of the episode (NaN where a sample is
    missing): from the controller's own episode time, which counts the samples the
    excitation is played on."""
    own = data.get("controller_t")
    t = data["t"] if own is None else np.where(np.isfinite(own), own, data["t"])
    k = np.rint(t / h).astype(np.int64)
    k -= 0 if own is not None and k.min() >= 0 else k.min()
    out = {}
    for name in names:
        col = np.full(int(k.max()) + 1, np.nan)
        col[k] = data[name]
        out[name] = col
    return out


def _configs(ep, args):
    """(PlantConfig, ControllerConfig) for the prediction: the bag's, or the scenario's
    with ``-p`` where the bag has no controller parameters; (None, None) if neither."""
    from adrc_controller.config import SCHEMA, ControllerConfig
    from theodolite_bag.episodes import plant_config

    from . import scenario
    from .gain_sets import gain_sets, overrides

    ctrl = {k: v for k, v in ep.controller_params.items() if k in SCHEMA}
    changes = overrides(args.p)
    if args.scenario or not ctrl:
        if not args.scenario:
            return None, None
        sc = scenario.load(args.scenario)
        cands = gain_sets(sc, changes)
        plant = sc.plant if not ep.plant_params else plant_config(ep.plant_params)
        return plant, cands[-1][1]
    cfg = ControllerConfig.from_values({**SCHEMA.defaults(), **ctrl, **changes})
    return plant_config(ep.plant_params), cfg


def excited_episodes(path, args) -> list:
    """The bag's episodes with an excitation (``--episode``: that one), in order."""
    from theodolite_bag.episodes import episodes
    from theodolite_bag.reader import BagError
    from theodolite_bag.streams import load

    eps = [
        e
        for e in episodes(load(path))
        if "excitation" in e.data and np.nanmax(np.abs(e.data["excitation"])) > 0
    ]
    if args.episode is not None:
        eps = [e for e in eps if str(e.index) == args.episode or e.name == args.episode]
    if not eps:
        raise BagError(f"{path}: no episode with an excitation in controller_state")
    if any("u" not in e.data or "y" not in e.data for e in eps):
        raise BagError(f"{path}: no voltage or angle per sample")
    return eps


def from_episode(ep, args) -> dict:
    """Everything the report shows, estimated from one episode of a bag."""
    from theodolite_bag.episodes import sample_time

    d = ep.data
    h = sample_time(ep)
    # no record before the limit (a foreign bag): the voltage sent is it
    d["u_cmd"] = np.where(np.isfinite(d.get("u_cmd", d["u"])), d.get("u_cmd", d["u"]), d["u"])
    truth = "true_u_applied" in d
    names = ["excitation", "y", "u", "u_cmd"] + ["true_u_applied"] * truth
    names += [n for n in ("v1", "v2", "z1", "z2") if n in d]
    s = _by_sample(d, h, names)
    # plant_truth of sample k+1 holds the voltage applied from k to k+1
    ua = np.append(s["true_u_applied"][1:], np.nan) if truth else None
    plant, cfg = _configs(ep, args)
    period, bins = args.period_samples, None
    if period is None and cfg is not None and cfg.excitation != "none":
        from adrc_controller import excitation

        design = excitation.design(cfg)  # its lines: a chirp's band, not its leakage
        period, bins = design.period, design.bins
    if period is None:
        period = fr.find_period(s["excitation"][np.isfinite(s["excitation"])])
    u_fb = s["u_cmd"] - s["excitation"]
    skip = round(args.settle / h)
    m = fr.estimate(s["excitation"], s["y"], s["u"], u_fb, period, h, ua, skip=skip, bins=bins)
    late, judged = fr.late_share(s["u"], ua) if truth else (math.nan, 0)
    return {
        "measurement": m,
        "plant": plant,
        "controller": cfg,
        "late": late,
        "judged": judged,
        "sample_time": h,
        "amplitude": float(np.nanmax(np.abs(s["excitation"]))),
        "zone": _fal_zone(s, cfg, plant, skip),
    }


def _fal_zone(s: dict, cfg, plant, start: int) -> tuple[float, float] | None:
    """The largest |e1|, |e2| of NLSEF over the measured periods, as shares of fal's
    linear zone delta (above 1: the loop left its small-signal model)."""
    if cfg is None or plant is None or cfg.law != "nlsef" or not {"v1", "z1"} <= s.keys():
        return None
    mpr = plant.model_per_rad
    e1 = np.nanmax(np.abs(s["v1"][start:] - s["z1"][start:])) * mpr
    e2 = np.nanmax(np.abs(s["v2"][start:] - s["z2"][start:])) * mpr
    return float(e1 / cfg.delta), float(e2 / cfg.delta)


def summary(res: dict) -> dict:
    """The figures: per response the deviation from the prediction, the margins."""
    m = res["measurement"]
    w = m.L.w
    out = {
        "lines": len(w),
        "band_rad_s": [float(w[0]), float(w[-1])],
        "periods_averaged": m.periods,
        "period_samples": m.period,
        "coherence_min": {k: float(r.coherence.min()) for k, r in m.responses().items()},
        "measured_margins": fr.margins(m.L).__dict__,
        "late_share": res["late"],
        "fal_zone_use": res["zone"],
        "amplitude_V": res["amplitude"],
    }
    if res["controller"] is None:
        return out
    from . import analysis

    plant, cfg = res["plant"], res["controller"]
    pred = {"delay 0": fr.prediction(plant, cfg, w)}
    if res["late"] > 0:  # realtime: commands that slipped a sample
        pred["delay 1"] = fr.prediction(plant, cfg, w, late=1.0)
        pred["late share"] = fr.prediction(plant, cfg, w, late=res["late"])
    res["predictions"] = pred
    out["deviation"] = {name: fr.deviations(m, p) for name, p in pred.items()}
    out["deviation_below_100"] = {
        name: fr.deviations(m, p, (0.0, 100.0)) for name, p in pred.items()
    }
    a = analysis.analyse(plant, cfg, 0)
    out["predicted_margins"] = {
        k: float(getattr(a, k))
        for k in ("gain_margin", "gain_margin_at", "lower_gain_margin", "phase_margin", "crossover")
    }
    if w[0] <= a.crossover <= w[-1] and np.abs(m.L.value).max() > 1e-12:
        # how far the loop's gain moved: |L| where the linear loop crosses over
        out["gain_at_linear_crossover_db"] = fr.gain_at(m.L, a.crossover)
    if res["late"] > 0:
        extra, tau = fr.transport_phase(m.L, pred["delay 0"]["L"], 100.0)
        out["transport"] = {"extra_phase_deg_below_100": extra, "delay_s": tau}
    return out


def print_report(sm: dict) -> None:
    print(
        f"{sm['lines']} lines {sm['band_rad_s'][0]:.4g}..{sm['band_rad_s'][1]:.4g} rad/s, "
        f"{sm['periods_averaged']} periods of {sm['period_samples']} samples averaged"
    )
    for name, dev in sm.get("deviation", {}).items():
        parts = ", ".join(f"{k} {db:.3f} dB {deg:.2f} deg" for k, (db, deg, _c) in dev.items())
        print(f"  against the prediction at {name}: {parts} (largest)")
    print(
        "  coherence (smallest): "
        + ", ".join(f"{k} {c:.5f}" for k, c in sm["coherence_min"].items())
    )
    mm = fr.MeasuredMargins(**sm["measured_margins"])
    pred = sm.get("predicted_margins")
    for name, text in mm.rows():
        line = f"  {name:20} {text}"
        if pred:
            key = {"gain margin": "gain_margin", "lower gain margin": "lower_gain_margin",
                   "phase margin": "phase_margin", "crossover": "crossover"}[name]  # fmt: skip
            line += f"   (predicted {pred[key]:.4g})"
        print(line)
    if math.isfinite(sm["late_share"]):
        print(f"  commands a sample late: {100 * sm['late_share']:.2f} %")
    if "transport" in sm:
        tr = sm["transport"]
        print(
            f"  transport: extra phase below 100 rad/s {tr['extra_phase_deg_below_100']:+.2f} deg "
            f"on average, as a delay of {tr['delay_s'] * 1e3:.3f} ms"
        )
    if sm["fal_zone_use"]:
        e1, e2 = sm["fal_zone_use"]
        print(f"  NLSEF errors at most {e1:.2f} (e1) and {e2:.2f} (e2) of fal's linear zone delta")


# -- command line --------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = doc_parser("theodolite-analyze measure", __doc__)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("-o", "--output", type=Path, help="live: the bag folder to create")
    src.add_argument("--bag", type=Path, help="estimate from this bag instead")
    p.add_argument(
        "--kind", choices=("multisine", "chirp"), default="multisine", help="the excitation"
    )
    p.add_argument(
        "--amplitude",
        type=_amplitudes,
        default=[0.05],
        help="peak of the excitation (V); several, comma-separated: an episode each",
    )
    p.add_argument("--low", type=float, default=2.0, help="lowest frequency (rad/s)")
    p.add_argument("--high", type=float, default=200.0, help="highest frequency (rad/s)")
    p.add_argument("--lines", type=int, default=20, help="multisine lines")
    p.add_argument(
        "--period-s", type=float, default=0.0, help="excitation period (s); 0: the shortest"
    )
    p.add_argument("--periods", type=int, default=3, help="periods averaged (at least 2)")
    p.add_argument("--settle", type=float, default=2.0, help="s left out first (the transient)")
    p.add_argument("--controller", default="controller", help="live: the controller node")
    p.add_argument("--plant", default="plant", help="live: the plant node (its ~/reset)")
    p.add_argument("--timeout", type=float, default=900.0, help="live: s of wall time at most")
    p.add_argument("-e", "--episode", help="bag: this episode only (default: each one excited)")
    p.add_argument(
        "--period-samples", type=int, help="bag: the excitation's period (default: found)"
    )
    p.add_argument("--scenario", help="bag: the prediction's controller/plant from this")
    p.add_argument(
        "-p", action="append", default=[], metavar="NAME=VALUE", help="controller, predicted"
    )
    p.add_argument("--plot", type=Path, help="PNG (default BAG-bode.png)")
    p.add_argument("--json", type=Path, help="also write the figures here")
    return p


def measure(args) -> int:
    from theodolite_common.outputs import check_file, replacing

    from . import frequency_plot

    if args.periods < 2 or args.settle < 0:
        raise ValueError("--periods must be at least 2 and --settle at least 0")
    bag = args.bag
    plot_out = check_file(args.plot or Path(f"{(bag or args.output).name}-bode.png"))
    json_out = check_file(args.json) if args.json else None
    if bag is None:
        from .measure_live import run_live

        bag = run_live(args)
        print(f"recorded into {bag}")
    results = []
    for ep in excited_episodes(bag, args):
        try:
            results.append(from_episode(ep, args))
        except fr.MeasurementError as err:
            print(f"episode {ep.index} ({ep.name}): {err}", file=sys.stderr)
    if not results:
        raise fr.MeasurementError(f"{bag}: no episode gives an estimate")
    summaries = []
    for res in results:
        sm = summary(res)
        if len(results) > 1:
            print(f"excitation {res['amplitude']:.4g} V:")
        print_report(sm)
        summaries.append(sm)
    late = summaries[0]["late_share"]
    mode = "lockstep" if not late > 0 else f"realtime, {100 * late:.1f} % of commands late"
    frequency_plot.bode(results[0], plot_out, f"frequency response of {bag} ({mode})")
    print(f"plot: {plot_out}")
    if len(results) > 1:
        amp_out = plot_out.with_name(f"{plot_out.stem}-amplitudes.png")
        print_amplitudes(summaries)
        res = results[0]
        pred = None
        if res["controller"] is not None:
            w = np.geomspace(res["measurement"].L.w[0], res["measurement"].L.w[-1], 300)
            pred = (w, fr.prediction(res["plant"], res["controller"], w)["L"])
        frequency_plot.loop_gains(
            [(f"{r['amplitude']:.3g} V", r["measurement"]) for r in results],
            pred,
            amp_out,
            f"loop gain against excitation amplitude ({bag}, {mode})",
        )
        print(f"plot: {amp_out}")
    if json_out is not None:
        out = summaries[0] if len(summaries) == 1 else {"amplitudes": summaries}
        with replacing(json_out) as tmp:
            tmp.write_text(json.dumps(_strict(out), indent=1), encoding="utf-8")
    return 0


def _strict(value):
    """JSON has no NaN or infinity: those (a margin with no crossing in the band) null."""
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


def _fmt(value, spec: str) -> str:
    if value is not None and math.isfinite(value):
        return format(value, spec)
    return format("none", ">" + spec.split(".")[0])


def print_amplitudes(summaries: list[dict]) -> None:
    """The margins and loop gain at crossover per excitation amplitude."""
    print(
        "excitation (V)  |L| at linear wc (dB)  crossover (rad/s)  phase margin (deg)  "
        "gain margin  min coherence L"
    )
    for sm in summaries:
        m = sm["measured_margins"]
        print(
            f"{sm['amplitude_V']:14.4g}  {_fmt(sm.get('gain_at_linear_crossover_db'), '21.2f')}  "
            f"{_fmt(m['crossover'], '17.4g')}  {_fmt(m['phase_margin'], '18.2f')}  "
            f"{_fmt(m['gain_margin'], '11.4g')}  {sm['coherence_min']['L']:15.3f}"
        )
    if "predicted_margins" in summaries[0]:
        p = summaries[0]["predicted_margins"]
        print(
            f"{'linear model':>14}  {0.0:21.2f}  {p['crossover']:17.4g}  "
            f"{p['phase_margin']:18.2f}  {p['gain_margin']:11.4g}"
        )


def main(argv) -> int:
    from rclpy.utilities import remove_ros_args

    from theodolite_bag.reader import BagError
    from theodolite_common.cli import one_line
    from theodolite_common.outputs import OutputError

    from .live import EpisodeError

    argv = list(argv)
    args = parser().parse_args(remove_ros_args(["x", *argv])[1:])
    args.ros_args = ["theodolite-analyze", *argv]
    errors = (BagError, OutputError, ValueError, EpisodeError, KeyboardInterrupt)
    return one_line("theodolite-analyze", lambda: measure(args), errors)
