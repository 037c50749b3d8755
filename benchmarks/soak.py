"""Soak: the 1 kHz realtime loop with recording, for a long time.

    .venv/bin/python benchmarks/soak.py                     # 600 s after a 30 s warm-up
    .venv/bin/python benchmarks/soak.py --duration 20 --warmup 5 --json soak.json

Runs ``theodolite-plant`` (realtime), ``theodolite-controller`` (a slow ramp, so it
always has something to do) and ``theodolite-record`` (the five loop topics) as
processes, each by its console script in a session of its own, in a ROS domain of its
own (``theodolite_common.isolation``). After the warm-up (the loop running and every
topic in the bag) it measures, for ``--duration`` seconds:

* memory: each process's RSS (``VmRSS`` in /proc/PID/status) at the start and the end
  of the measured window, and the peak of samples taken every few seconds;
* completeness: then ``theodolite-record`` is stopped (SIGINT) while the nodes still
  publish, and the bag is checked against what was published.

Completeness, and where each number comes from. The bag does not carry DDS
publication sequence numbers (MCAP ``sequence`` is 0, as rosbag2 writes), but the
recorder sees them while recording (raw subscriptions hand them over with each
message) and reports, at close, per topic the messages written and the gaps in the
publication sequence numbers between the first and the last one recorded. So
"recorded = published" for a topic means: recorder gaps 0 (published in the span =
recorded + gaps), and bag count = recorder count. Independently of the recorder, from
the bag's content:

* ``plant_truth``: the model time index k = t/T of every row; it advances by exactly
  one per integrated sample (skipped samples do not advance it), so k must run without
  a gap or a repeat: an exact check that no message was lost.
* ``encoder``: stamps on the 1 ms grid, strictly increasing; a step of n > 1 ms means
  n - 1 samples the plant never produced (it skips ahead after a stall of more than 50
  samples and logs it), not a lost message: the publication sequence numbers, which
  count publications, tell the two apart.
* ``controller_state``: row stamps strictly increasing and each one an encoder stamp
  of the bag (the controller answers real samples only).

Also reported: plant samples skipped, watchdog trips, controller outages (from the
nodes' logs). Exit status 0 if every process grew less than ``--max-growth`` MB and
every topic is complete.
"""

from __future__ import annotations

import argparse
import bisect
import json
import os
import re
import signal
import sys
import tempfile
import time
from contextlib import suppress
from pathlib import Path

from theodolite_common.processes import Processes, interrupt_on_sigterm, wait_until

BIN = Path(sys.executable).parent
T_NS = 1_000_000  # the loop's 1 ms
TOPICS = ("/encoder", "/plant_truth", "/motor_voltage", "/controller_state")
CONTROLLER_PARAMS = {
    "reference_mode": "ramp",
    "reference_rate": 0.2,  # rad/s: 120 rad in 10 minutes
    "reference_target": 1.0e5,
}


def rss_kb(proc) -> int:
    """Resident memory of a process (VmRSS in /proc/PID/status), kB."""
    with open(f"/proc/{proc.pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for {proc.name}")


def _ros_args(params: dict) -> list[str]:
    out = ["--ros-args"]
    for k, v in params.items():
        out += ["-p", f"{k}:={v}"]
    return out


# --- reading the bag -----------------------------------------------------------------------


def streamed_topics(mcap_path: Path) -> dict[str, int]:
    """Messages per topic in the complete chunks of a bag still being written."""
    from mcap.stream_reader import StreamReader

    counts, topics = {}, {}
    if not mcap_path.exists():
        return counts
    with open(mcap_path, "rb") as f, suppress(Exception):
        for rec in StreamReader(f).records:
            kind = type(rec).__name__
            if kind == "Channel":
                topics[rec.id] = rec.topic
            elif kind == "Message":
                t = topics.get(rec.channel_id)
                counts[t] = counts.get(t, 0) + 1
    return counts


def check_bag(bag: Path) -> dict:
    """Counts per topic from three readers, and the content sequences described above."""
    from mcap.reader import make_reader

    from theodolite_bag import streams
    from theodolite_bag.reader import Bag

    with Bag(bag) as b:  # rosbags, strict: metadata, footer, profile, type hashes
        rosbags_counts = {t.name: t.count for t in b.topics}
        counts: dict[str, int] = {}
        for topic, *_ in b.raw(TOPICS):
            counts[topic] = counts.get(topic, 0) + 1
    with open(bag / f"{bag.name}_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    channels = {cid: ch.topic for cid, ch in summary.channels.items()}
    stats = summary.statistics.channel_message_counts
    mcap_counts = {channels[cid]: n for cid, n in stats.items()}
    rec = streams.load(bag).streams
    enc = rec["encoder"].cols["stamp_ns"].tolist() if "encoder" in rec else []
    truth, state = rec.get("plant_truth"), rec.get("controller_state")
    truth_k = [round(t / 1e-3) for t in truth.cols["t"].tolist()] if truth else []
    state_stamps = [round(s * 1e9) for s in state.cols["stamp"].tolist()] if state else []
    n_rows = {"/plant_truth": len(truth or ()), "/controller_state": len(state or ())}
    out = {"counts": counts, "rows": n_rows, "rosbags_counts": rosbags_counts}
    out["mcap_counts"] = mcap_counts

    steps = [b - a for a, b in zip(enc, enc[1:], strict=False)]
    out["encoder"] = {
        "off_grid_or_backwards": sum(1 for s in steps if s <= 0 or s % T_NS),
        "stamp_gaps": sum(1 for s in steps if s > T_NS),
        "samples_not_produced": sum(s // T_NS - 1 for s in steps if s > T_NS and s % T_NS == 0),
    }
    k_steps = [b - a for a, b in zip(truth_k, truth_k[1:], strict=False)]
    out["plant_truth"] = {
        "k_first": truth_k[0] if truth_k else None,
        "k_last": truth_k[-1] if truth_k else None,
        "missing": sum(s - 1 for s in k_steps if s > 1),
        "repeated_or_backwards": sum(1 for s in k_steps if s < 1),
    }
    # the stamp travels as float seconds: match within 1 us
    enc_sorted = sorted(enc)

    def on_grid(stamp):
        i = bisect.bisect_left(enc_sorted, stamp - 1000)
        return i < len(enc_sorted) and abs(enc_sorted[i] - stamp) <= 1000

    first, last = (enc_sorted[0], enc_sorted[-1]) if enc_sorted else (0, 0)
    inside = [s for s in state_stamps if first <= s <= last]
    out["controller_state"] = {
        "not_increasing": sum(
            1 for a, b in zip(state_stamps, state_stamps[1:], strict=False) if b <= a
        ),
        "not_an_encoder_stamp": sum(1 for s in inside if not on_grid(s)),
    }
    return out


def parse_recorder_close(text: str) -> dict[str, dict]:
    """``theodolite-record: closed PATH: /a 12, /b 7 (2 gaps)`` -> counts and gaps."""
    m = re.search(r"theodolite-record: closed (.+?): (.*)$", text, re.MULTILINE)
    if m is None:
        return {}
    out = {}
    for item in m.group(2).split(", "):
        im = re.match(r"(\S+) (\d+)(?: \((\d+) gaps\))?$", item.strip())
        if im:
            out[im.group(1)] = {"count": int(im.group(2)), "gaps": int(im.group(3) or 0)}
    return out


# --- the run -----------------------------------------------------------------------------


def run(duration: float, warmup: float, out_dir: Path, sample_every: float = 5.0, log=print):
    """Run the soak; return the results dict (see main() for the table)."""

    out_dir.mkdir(parents=True, exist_ok=True)
    bag = out_dir / "soak"
    procs = Processes(out_dir)
    result: dict = {"duration": duration, "warmup": warmup, "load_before": os.getloadavg()}
    try:
        procs.start([BIN / "theodolite-plant"], name="plant")
        procs.start(
            [BIN / "theodolite-controller", *_ros_args(CONTROLLER_PARAMS)], name="controller"
        )
        procs.start([BIN / "theodolite-record", "-o", bag, *TOPICS], name="recorder")
        seen: dict[str, int] = {}

        def up() -> bool:  # every loop topic has complete chunks in the bag
            procs.check_alive()
            seen.update(streamed_topics(bag / "soak_0.mcap"))
            return all(seen.get(t, 0) > 0 for t in TOPICS)

        if not wait_until(up, 120.0, period=0.5):
            raise RuntimeError(f"the loop did not come up within 120 s: {seen}")
        log(f"loop up and recorded; warming up for {warmup:g} s")
        time.sleep(warmup)

        rss0 = {p.name: rss_kb(p) for p in procs}
        peak = dict(rss0)
        t0 = time.monotonic()
        start_mb = ", ".join(f"{n} {kb / 1024:.1f}" for n, kb in rss0.items())
        log(f"measuring for {duration:g} s; RSS at start (MB): {start_mb}")
        next_report = t0 + 60.0
        while (now := time.monotonic()) < t0 + duration:
            time.sleep(min(sample_every, t0 + duration - now))
            procs.check_alive()
            for p in procs:
                peak[p.name] = max(peak[p.name], rss_kb(p))
            if time.monotonic() >= next_report:
                next_report += 60.0
                now_mb = ", ".join(f"{p.name} {rss_kb(p) / 1024:.1f}" for p in procs)
                log(f"  {time.monotonic() - t0:5.0f} s: RSS (MB) {now_mb}")
        rss1 = {p.name: rss_kb(p) for p in procs}
        result["measured_s"] = time.monotonic() - t0
        result["memory_kb"] = {
            n: {"start": rss0[n], "end": rss1[n], "peak": max(peak[n], rss1[n]),
                "growth": rss1[n] - rss0[n]}
            for n in rss0
        }  # fmt: skip

        # stop the recorder while the loop still publishes: the bag's span is all loop
        code = procs["recorder"].stop(signal.SIGINT, timeout=120.0)
        recorder_out = procs["recorder"].output(None)
        result["recorder_exit"] = code
        result["recorder"] = parse_recorder_close(recorder_out)
        for name in ("controller", "plant"):
            result[f"{name}_exit"] = procs[name].stop(signal.SIGINT)
        plant_log, controller_log = procs["plant"].output(None), procs["controller"].output(None)
        result["plant_log"] = {
            "skip_warnings": plant_log.count("samples behind the clock"),
            "watchdog_trips": _last_count(r"watchdog trips (\d+)", plant_log),
            "skipped_samples": _last_count(r"skipped samples (\d+)", plant_log),
        }
        result["controller_log"] = {
            "outages": _last_count(r"feedback outages (\d+)", controller_log)
        }
        result["load_after"] = os.getloadavg()
        result["bag"] = check_bag(bag)
        result["bag_path"] = str(bag)
    finally:
        procs.stop_all()
    result["verdict"] = verdict(result)
    return result


def _last_count(pattern: str, log: str) -> int | None:
    """A counter from a node's closing log line (None: the node did not get to say it)."""
    found = re.findall(pattern, log)
    return int(found[-1]) if found else None


def verdict(result: dict, max_growth_mb: float = 20.0) -> dict:
    """Which checks failed (empty: all passed)."""
    failed = {}
    for n, m in result.get("memory_kb", {}).items():
        if m["growth"] / 1024 >= max_growth_mb:
            failed[f"memory {n}"] = f"grew {m['growth'] / 1024:.1f} MB"
    bag = result.get("bag", {})
    rec = result.get("recorder", {})
    for topic in TOPICS:
        n_bag = bag.get("counts", {}).get(topic, 0)
        r = rec.get(topic)
        if r is None:
            failed[topic] = "not in the recorder's summary"
            continue
        if r["gaps"]:
            failed[topic] = f"{r['gaps']} publication sequence gaps"
        if not (
            n_bag == r["count"] == bag["rosbags_counts"].get(topic) == bag["mcap_counts"].get(topic)
        ):
            failed[f"{topic} count"] = (
                f"bag {n_bag}, recorder {r['count']}, rosbags "
                f"{bag['rosbags_counts'].get(topic)}, mcap {bag['mcap_counts'].get(topic)}"
            )
        if n_bag == 0:
            failed[f"{topic} empty"] = "no message"
    if bag.get("plant_truth", {}).get("missing") or bag.get("plant_truth", {}).get(
        "repeated_or_backwards"
    ):
        failed["plant_truth sequence"] = str(bag["plant_truth"])
    if bag.get("encoder", {}).get("off_grid_or_backwards"):
        failed["encoder stamps"] = str(bag["encoder"])
    cs = bag.get("controller_state", {})
    if cs.get("not_increasing") or cs.get("not_an_encoder_stamp"):
        failed["controller_state stamps"] = str(cs)
    if result.get("recorder_exit") != 0:
        failed["recorder exit"] = str(result.get("recorder_exit"))
    return failed


def table(result: dict) -> str:
    lines = []
    lines.append(
        f"soak: {result.get('measured_s', 0):.0f} s measured after a {result['warmup']:g} s "
        f"warm-up; load average before {', '.join(f'{x:.2f}' for x in result['load_before'])}"
        + (
            f", after {', '.join(f'{x:.2f}' for x in result['load_after'])}"
            if "load_after" in result
            else ""
        )
    )
    lines.append("")
    lines.append(
        f"{'process':<12}{'RSS start MB':>14}{'end MB':>10}{'peak MB':>10}{'growth MB':>11}"
    )
    for n, m in result.get("memory_kb", {}).items():
        lines.append(
            f"{n:<12}{m['start'] / 1024:>14.1f}{m['end'] / 1024:>10.1f}"
            f"{m['peak'] / 1024:>10.1f}{m['growth'] / 1024:>11.2f}"
        )
    lines.append("")
    bag, rec = result.get("bag", {}), result.get("recorder", {})
    lines.append(
        f"{'topic':<20}{'in bag':>9}{'recorder':>10}{'seq gaps':>10}{'published':>11}"
        f"{'rosbags':>9}{'mcap':>9}"
    )
    for topic in TOPICS:
        r = rec.get(topic, {"count": -1, "gaps": -1})
        lines.append(
            f"{topic:<20}{bag.get('counts', {}).get(topic, 0):>9}{r['count']:>10}{r['gaps']:>10}"
            f"{r['count'] + max(r['gaps'], 0):>11}{bag.get('rosbags_counts', {}).get(topic, 0):>9}"
            f"{bag.get('mcap_counts', {}).get(topic, 0):>9}"
        )
    lines.append("  (published = recorded + gaps in the publication sequence numbers, between")
    lines.append("   the first and the last message recorded; counted by theodolite-record)")
    if bag:
        e, pt, cs = bag["encoder"], bag["plant_truth"], bag["controller_state"]
        lines.append("")
        lines.append(
            f"plant_truth model index k {pt['k_first']}..{pt['k_last']}: missing {pt['missing']}, "
            f"repeated {pt['repeated_or_backwards']}"
        )
        lines.append(
            f"encoder stamps: {e['stamp_gaps']} jumps, {e['samples_not_produced']} samples the "
            f"plant skipped after stalls; off the 1 ms grid or backwards: "
            f"{e['off_grid_or_backwards']}"
        )
        lines.append(
            f"controller_state stamps: not increasing {cs['not_increasing']}, not an encoder "
            f"stamp {cs['not_an_encoder_stamp']}"
        )
    pl, cl = result.get("plant_log", {}), result.get("controller_log", {})
    if pl:
        lines.append(
            f"plant: {pl['watchdog_trips']} watchdog trips, {pl['skipped_samples']} samples "
            f"skipped; controller: {cl['outages']} feedback outages (counted by the nodes)"
        )
    failed = result.get("verdict", {})
    lines.append("")
    lines.append(
        "PASS" if not failed else "FAIL: " + "; ".join(f"{k}: {v}" for k, v in failed.items())
    )
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=600.0, help="measured seconds (600)")
    p.add_argument("--warmup", type=float, default=30.0, help="seconds before measuring (30)")
    p.add_argument("--out", type=Path, help="folder for the bag and logs (default: a temp dir)")
    p.add_argument("--json", type=Path, help="also write the results here")
    p.add_argument("--max-growth", type=float, default=20.0, help="MB per process (20)")
    args = p.parse_args(argv)

    from theodolite_common.isolation import claim_domain

    domain = claim_domain()  # a domain of its own, inherited by the three processes
    out = args.out or Path(tempfile.mkdtemp(prefix="soak-"))
    print(f"soak in {out}, ROS_DOMAIN_ID={domain}", flush=True)
    interrupt_on_sigterm()  # SIGTERM ends the run like Ctrl-C: run() stops every process
    result = run(args.duration, args.warmup, out, log=lambda s: print(s, flush=True))
    result["verdict"] = verdict(result, args.max_growth)
    print(table(result))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0 if not result["verdict"] else 1


if __name__ == "__main__":
    sys.exit(main())
