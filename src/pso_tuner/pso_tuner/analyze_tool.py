"""``theodolite-analyze``: loop margins of a controller on the plant's linear part.

    theodolite-analyze                                   # S1's controller, each sweep value
    theodolite-analyze --scenario S2 --delay 1 -o s2     # + a sample of computation delay
    theodolite-analyze -p omega_o=30 -p omega_c=8        # any controller parameters
    theodolite-analyze measure -o bags/fr                # measured on the live graph

Prints gain and phase margin, crossover, closed-loop bandwidth and sensitivity peak per
gain set (pso_tuner.analysis says how they are computed and when they are exact), and
writes a Bode plot of the loop gain and the linear model's step response beside the
batch simulator's on the frictionless plant. ``measure`` measures the loop's frequency
response on the running graph, or from a bag, beside this prediction
(``theodolite-analyze measure --help``; pso_tuner.measure_tool).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from theodolite_common.cli import doc_parser

from . import analysis, scenario
from .gain_sets import gain_sets, overrides


def plot(rows, plant, out: Path, delay: int) -> None:
    import control

    from adrc_controller.controller import S_V1, S_V2
    from theodolite_bag.plot import _plt
    from theodolite_common.outputs import replacing

    from . import sim

    plt = _plt()
    fig, (am, ap, ay) = plt.subplots(3, 1, figsize=(9, 10))
    for label, cfg, _m in rows:
        L = analysis.loop_gain(plant, cfg, delay)
        w = np.geomspace(1e-2, math.pi / cfg.sample_time * 0.999, 2000)
        Lw = np.asarray(control.frequency_response(L, w).complex).ravel()
        am.semilogx(w, 20 * np.log10(np.abs(Lw)), label=label)
        ap.semilogx(w, np.degrees(np.unwrap(np.angle(Lw))), label=label)
        frictionless = plant.replace(fc=0.0, fs=0.0, ripple_amplitude=0.0, encoder_cpr=0, U0=1e9)
        n = int(round(3.0 / cfg.sample_time))
        ref = np.full(n, math.radians(0.4))
        cfg_free = cfg.replace(voltage_limit=1e9)
        tr = sim.run_traces(sim.make_batch(frictionless, cfg_free, ref), record_state=True)
        y = analysis.step_response(frictionless, cfg_free, tr.state[0][:, [S_V1, S_V2]])
        line = ay.plot(tr.t, np.degrees(y), label=f"{label}: linear model")[0]
        ay.plot(tr.t, np.degrees(tr.y[0]), ls="--", color=line.get_color(), label="batch simulator")
    am.axhline(0.0, color="k", lw=0.6)
    ap.axhline(-180.0, color="k", lw=0.6)
    am.set_ylabel("|L| (dB)")
    ap.set_ylabel("phase of L (deg)")
    ap.set_xlabel("frequency (rad/s)")
    ay.set_ylabel("angle (deg)")
    ay.set_xlabel("time (s), 0.4 deg step, frictionless plant, no limit")
    for ax in (am, ap, ay):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    am.set_title(f"loop gain at the plant input (delay {delay} sample)", fontsize=10)
    fig.tight_layout()
    with replacing(out) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def main(argv=None) -> int:
    from theodolite_common.outputs import OutputError, check_file

    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["measure"]:
        from . import measure_tool

        return measure_tool.main(argv[1:])

    ap = doc_parser("theodolite-analyze", __doc__, epilog=False)
    ap.add_argument("--scenario", default="S1", help="scenario name or TOML (default S1)")
    ap.add_argument("--delay", type=int, choices=(0, 1), default=0, help="computation delay")
    ap.add_argument("-p", action="append", default=[], metavar="NAME=VALUE", help="controller")
    ap.add_argument("-o", "--output", type=Path, help="PNG (default ANALYSIS-SCENARIO.png)")
    args = ap.parse_args(argv)
    try:
        sc = scenario.load(args.scenario)
        out = check_file(args.output or Path(f"analysis-{sc.id}.png"))
        sets = gain_sets(sc, overrides(args.p))  # a sweep's values are its candidates
        rows = []
        for label, cfg in sets:
            try:
                rows.append((label, cfg, analysis.analyse(sc.plant, cfg, args.delay)))
            except analysis.NotLinearisable as err:
                print(f"{label}: {err}")
    except (scenario.ScenarioError, OutputError, ValueError, TypeError) as err:
        print(f"theodolite-analyze: {err}", file=sys.stderr)
        return 1
    if not rows:
        print("theodolite-analyze: no gain set has a linear model", file=sys.stderr)
        return 1
    for label, _cfg, m in rows:
        print(f"{label} ({sc.id}, delay {args.delay}):")
        for name, text in m.rows():
            print(f"  {name:24} {text}")
    plot(rows, sc.plant, out, args.delay)
    print(f"plot: {out}")
    return 0


def _main_safe(argv=None) -> int:
    from theodolite_common.cli import one_line

    return one_line("theodolite-analyze", lambda: main(argv), ())


if __name__ == "__main__":
    sys.exit(_main_safe())
