"""``theodolite-bag``: inspect rosbag2 MCAP bags offline (no ROS graph needed).

    theodolite-bag info BAG                     topics, types, counts, rates, episodes
    theodolite-bag metrics BAG                  the simulator's metrics per episode
    theodolite-bag plot BAG -o out.png          angle, error, voltage, velocity, z3 vs truth
    theodolite-bag export BAG -o out.csv        episode samples (or --topic T) as CSV
    theodolite-bag recover BAG                  rebuild a bag whose recorder was killed

BAG is a bag directory or a bare ``.mcap``. Works for this project's bags and any
rosbag2 MCAP bag with these message types (docs/graph.md); episodes come from the
tuner's markers, else from the plant's episode numbers, else the whole bag.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from theodolite_common.cli import doc_parser


def _episodes(args, require_samples: bool = True):
    """The selected episodes; with ``require_samples``, a bag without the servo
    topics, or an episode without samples, is an error that names what is missing."""
    from .episodes import episodes
    from .reader import BagError
    from .streams import ROLES, load

    rec = load(args.bag, args.prefix)
    if require_samples and not {"encoder", "controller_state"} & rec.streams.keys():
        under = f" under {args.prefix}" if args.prefix else ""
        raise BagError(
            f"{args.bag}: no servo samples: no topic */encoder ({ROLES['encoder']}) or "
            f"*/controller_state ({ROLES['controller_state']}){under} with messages"
        )
    eps = episodes(rec, args.prefix)
    if getattr(args, "episode", None):
        wanted = set(args.episode)
        eps = [ep for ep in eps if ep.index in wanted or ep.name in wanted]
        if not eps:
            raise BagError(f"{args.bag}: no episode {sorted(wanted, key=str)}")
    for ep in eps:
        for note in ep.notes if ep.n or require_samples else ():
            warn(f"episode {ep.index} ({ep.name}): {note}")
    return rec, eps


def warn(text: str) -> None:
    print(f"theodolite-bag: warning: {text}", file=sys.stderr)


# -- info ----------------------------------------------------------------------------


def topic_spans(bag) -> dict[str, tuple[int, int, int]]:
    """topic -> (count, first log ns, last log ns), from one pass without decoding."""
    spans = {}
    for topic, _type, log, _data in bag.raw():
        n, a, b = spans.get(topic, (0, log, log))
        spans[topic] = (n + 1, min(a, log), max(b, log))
    return spans


def info(args) -> dict:
    from .reader import Bag

    with Bag(args.bag) as bag:
        spans = topic_spans(bag)
        topics = [
            {
                "name": t.name,
                "type": t.type,
                "count": spans.get(t.name, (0,))[0],
                "rate_hz": _rate(spans.get(t.name)),
            }
            for t in bag.topics
        ]
        start, end = bag.start_ns, bag.end_ns
        count = sum(t["count"] for t in topics)
    rec, eps = _episodes(args, require_samples=False)
    out = {
        "bag": str(args.bag),
        "messages": count,
        "start_ns": start if count else 0,
        "duration_s": (end - start) * 1e-9 if count else 0.0,
        "topics": topics,
        "derived": dict(rec.derived),  # role -> the topic whose rows stand in for it
        "episodes": [
            {
                "index": ep.index,
                "name": ep.name,
                "plant_episode": ep.plant_episode,
                "start_s": (ep.start_ns - start) * 1e-9,
                "duration_s": _dur(ep),
                "samples": ep.n,
                "gains": (ep.start_marker or {}).get("gains"),
            }
            for ep in eps
        ],
    }
    if args.json:
        print(json.dumps(out, indent=2, default=str))
        return out
    print(f"bag:       {args.bag}")
    print(f"messages:  {count}")
    print(f"duration:  {out['duration_s']:.3f} s")
    width = max((len(t["name"]) for t in topics), default=5)
    twidth = max((len(t["type"]) for t in topics), default=4)
    print("topics:")
    for t in topics:
        rate = "" if t["rate_hz"] is None else f"{t['rate_hz']:9.1f} Hz"
        print(f"  {t['name']:<{width}}  {t['type']:<{twidth}}  {t['count']:8d} msgs {rate}")
    names = {t["name"] for t in topics}
    for role, source in rec.derived.items():
        if rec.roles.get(role) in names:
            print(f"  ({rec.roles[role]}: written by the recorder from the rows of {source})")
        else:
            print(f"  ({role}: no topic; read from the rows of {source})")
    print(f"episodes:  {len(eps)}")
    for e in out["episodes"]:
        print(
            f"  [{e['index']}] {e['name']}: plant episode {e['plant_episode']}, "
            f"starts {e['start_s']:.3f} s, {e['duration_s']:.3f} s, {e['samples']} samples"
        )
    return out


def _rate(span):
    # a rate of a handful of events (markers, parameter changes) would mislead
    if not span or span[0] < 10 or span[2] <= span[1]:
        return None
    return (span[0] - 1) / ((span[2] - span[1]) * 1e-9)


def _dur(ep) -> float:
    t = ep.data.get("t")
    if t is not None and len(t) > 1:
        return float(t[-1] - t[0])
    return (ep.end_ns - ep.start_ns) * 1e-9


# -- metrics -------------------------------------------------------------------------


def metrics_cmd(args) -> int:
    from theodolite_common import metrics as m

    from .episodes import episode_metrics

    _, eps = _episodes(args)
    rows = []
    for ep in eps:
        row = {
            "episode": ep.index,
            "name": ep.name,
            "plant_episode": ep.plant_episode,
            "samples": ep.n,
        }
        try:
            values = episode_metrics(ep)
        except ValueError as err:
            row["error"] = str(err)
        else:
            row.update(m.in_degrees(values) if args.deg else values)
        reported = (ep.end_marker or {}).get("itae")
        if isinstance(reported, int | float):  # the tuner's own figure, to compare
            row["marker_itae"] = math.degrees(reported) if args.deg else reported
        rows.append(row)
    failed = [row for row in rows if "error" in row]
    if args.json:
        print(json.dumps(rows, indent=2, default=float))
    else:
        _print_metrics(rows, m.UNITS, args.deg)
    for row in failed:
        print(f"theodolite-bag: {args.bag}: {row['error']}", file=sys.stderr)
    return 1 if failed else 0


def _print_metrics(rows, units, deg: bool) -> None:
    units = dict(units)
    if deg:
        units = {k: v.replace("rad", "deg") for k, v in units.items()}
    for row in rows:
        print(
            f"[{row['episode']}] {row['name']} (plant episode {row['plant_episode']}, "
            f"{row['samples']} samples)"
        )
        if "error" in row:
            print(f"    {row['error']}")
        for key, value in row.items():
            if key in units or key == "marker_itae":
                unit = units.get(key, units["itae"])
                print(f"    {key:<20} {value:12.6g} {unit}")


# -- plot, export, recover -----------------------------------------------------------


def plot_cmd(args) -> int:
    from theodolite_common.outputs import check_file

    out = check_file(args.output or Path(Path(args.bag).name + ".png"))
    files = plot_bag(
        args.bag,
        out,
        overlay=args.overlay,
        deg=not args.rad,
        episodes=args.episode,
        prefix=args.prefix,
    )
    for f in files:
        print(f)
    return 0


def plot_bag(
    bag, out, *, overlay=False, deg=True, episodes=None, prefix="", title=None
) -> list[Path]:
    """``theodolite-bag plot``: the figure(s) of the bag's episodes (``episodes``:
    indices or names, default all) in ``out``; the files written. The tuner draws its
    before/after figure with this too."""
    from .plot import plot_episodes

    args = argparse.Namespace(bag=Path(bag), prefix=prefix, episode=episodes)
    _, eps = _episodes(args)
    return plot_episodes(eps, out, overlay=overlay, deg=deg, title=title or Path(bag).name)


def export_cmd(args) -> int:
    from theodolite_common.outputs import check_file

    from .export import episodes_csv, topic_csv
    from .reader import Bag, BagError

    out = check_file(args.output or Path(Path(args.bag).name + ".csv"))
    if args.topic:
        with Bag(args.bag) as bag:
            counts = {t.name: t.count for t in bag.topics}
            if not counts.get(args.topic):
                known = ", ".join(sorted(counts)) or "none"
                why = "has no messages" if args.topic in counts else "is not in the bag"
                raise BagError(f"{args.bag}: topic {args.topic} {why} (topics: {known})")
            n = topic_csv(bag, args.topic, out)
    else:
        _, eps = _episodes(args)
        if not any(ep.n for ep in eps):
            raise BagError(f"{args.bag}: the selected episodes have no samples")
        n = episodes_csv(eps, out)
    print(f"{out}: {n} rows")
    return 0


def recover_cmd(args) -> int:
    from .recover import is_complete, recover

    if args.output is None and is_complete(args.bag) and not args.force:
        print(f"{args.bag} is complete; nothing to recover (--force rebuilds it anyway)")
        return 0
    rep = recover(args.bag, args.output, keep=not args.delete_damaged)
    counts = ", ".join(f"{k} {v}" for k, v in sorted(rep.counts.items()))
    print(f"recovered {rep.messages} messages into {rep.bag}: {counts}")
    if rep.last_log_ns:
        print(f"last message received at {rep.last_log_ns} ns")
    if rep.damaged_copy is not None:
        print(f"the damaged file is kept as {rep.damaged_copy}")
    return 0


# -- command line --------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = doc_parser("theodolite-bag", __doc__)
    sub = p.add_subparsers(dest="command", required=True)

    def cmd(name, func, help_):
        s = sub.add_parser(name, help=help_)
        s.add_argument("bag", type=Path, help="bag directory or .mcap file")
        s.set_defaults(func=func)
        if name != "recover":
            s.add_argument(
                "--prefix", default="", help="only topics under this namespace (one rig of several)"
            )
        if name in ("metrics", "plot", "export"):
            s.add_argument(
                "-e",
                "--episode",
                type=_episode_key,
                action="append",
                help="episode index or name (repeatable; default all)",
            )
        return s

    s = cmd("info", info, "topics, types, counts, rates, duration, episodes")
    s.add_argument("--json", action="store_true")
    s = cmd("metrics", metrics_cmd, "per-episode metrics (same code as the simulator)")
    s.add_argument("--json", action="store_true")
    s.add_argument("--deg", action="store_true", help="angles in degrees (default SI)")
    s = cmd("plot", plot_cmd, "PNG per episode, or --overlay")
    s.add_argument("-o", "--output", type=Path, help="PNG file (default BAGNAME.png)")
    s.add_argument("--overlay", action="store_true", help="all episodes on one figure")
    s.add_argument("--rad", action="store_true", help="angles in rad (default deg)")
    s = cmd("export", export_cmd, "CSV of the episodes' samples, or of one --topic")
    s.add_argument("-o", "--output", type=Path, help="CSV file (default BAGNAME.csv)")
    s.add_argument("--topic", help="export this topic's messages, flattened, instead")
    s = cmd("recover", recover_cmd, "rebuild a bag left by a killed recorder")
    s.add_argument(
        "-o", "--output", type=Path, help="write the recovered bag here (default: in place)"
    )
    s.add_argument(
        "--delete-damaged",
        action="store_true",
        help="in place: do not keep the damaged file as .mcap.damaged",
    )
    s.add_argument("--force", action="store_true", help="rebuild even a complete bag")
    return p


def _episode_key(text: str):
    return int(text) if text.isdigit() else text


def main(argv=None) -> int:
    from theodolite_common.cli import one_line
    from theodolite_common.outputs import OutputError

    from .reader import BagError

    args = parser().parse_args(sys.argv[1:] if argv is None else argv)
    return one_line("theodolite-bag", lambda: args.func(args), (BagError, OutputError, ValueError))


if __name__ == "__main__":
    sys.exit(main())
