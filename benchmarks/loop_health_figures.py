"""The figures of ``loop_health.py``: a recording of the loop's topics read back
(:func:`read_bag`) and turned into the encoder's timing, each tick's command and the
commands the plant applied in time (:func:`analyse`); loop_health.py's docstring says
what each figure means.
"""

from __future__ import annotations

import math
import struct
import sys
from pathlib import Path

import numpy as np

T_NS = 1_000_000  # 1 kHz
LOOP_TOPICS = ("encoder", "motor_voltage", "controller_state", "plant_truth")


def read_bag(bag: Path) -> dict:
    """Per topic: log times, publish times, and the decoded fields the figures need."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    from theodolite_common import diagnostics

    out = {t: {"log": [], "pub": [], "val": []} for t in LOOP_TOPICS}
    labels = {}
    with open(bag / f"{bag.name}_0.mcap", "rb") as f:
        for _schema, channel, msg in make_reader(f).iter_messages():
            topic = channel.topic.lstrip("/")
            if topic not in out:
                continue
            d, rec = msg.data, out[topic]
            if topic == "encoder":
                sec, nsec, n = struct.unpack_from("<iII", d, 4)
                val = (sec * 1_000_000_000 + nsec, int(d[16 : 16 + n - 1] or -1))
            elif topic == "motor_voltage":
                val = struct.unpack_from("<d", d, 4)[0]
            else:
                # batches of rows (theodolite_common.diagnostics): one entry per row
                labels[topic], table = diagnostics.rows(deserialize_message(d, Float64MultiArray))
                for row in table:
                    rec["log"].append(msg.log_time)
                    rec["pub"].append(msg.publish_time)
                    rec["val"].append(row)
                continue
            rec["log"].append(msg.log_time)
            rec["pub"].append(msg.publish_time)
            rec["val"].append(val)
    for t, rec in out.items():
        rec["log"] = np.array(rec["log"], dtype=np.int64)
        rec["pub"] = np.array(rec["pub"], dtype=np.int64)
        if rec["val"] and isinstance(rec["val"][0], np.ndarray):
            rec["val"] = np.vstack(rec["val"])
        else:
            rec["val"] = np.array(rec["val"])
        if t in labels:
            rec["fields"] = {name: i for i, name in enumerate(labels[t])}
    return out


def pct(a, q) -> float:
    return float(np.percentile(a, q)) if len(a) else math.nan


def analyse(rec: dict, run: dict, duration: float) -> dict:
    """The figures of episode 1 of a recording (:func:`read_bag`) of ``run``."""
    n = int(round(duration * 1e9 / T_NS))
    enc = rec["encoder"]
    stamps = enc["val"][:, 0].astype(np.int64)
    sel = np.flatnonzero(enc["val"][:, 1] == 1)
    # a plant that stalled skipped samples (its schedule jumps ahead, its episode time
    # does not): the figures then cover the samples it did produce in the run
    fig = {"samples": min(n, len(sel)), "samples_due": n}
    n = fig["samples"]
    if n < 1000:
        raise RuntimeError(f"episode 1 has only {len(sel)} encoder samples in the bag")
    sel = sel[:n]
    e = {"stamp": stamps[sel], "pub": enc["pub"][sel], "log": enc["log"][sel]}
    fig.update(_encoder_figures(e))
    s_stamp, s_u, s_t = _commands(rec, e, fig)
    fig.update(_truth_figures(rec, run, e, n, s_stamp, s_u, s_t))
    return fig


def _encoder_figures(e: dict) -> dict:
    """When the plant sent its samples and when the recorder had them."""
    period, recv = np.diff(e["pub"]) / 1e6, np.diff(e["log"]) / 1e6
    late = (e["pub"] - e["stamp"]) / 1e6  # the plant's own lateness against its schedule
    return {
        "encoder_period_ms": {"p50": pct(period, 50), "p99": pct(period, 99),
                              "max": float(period.max())},
        "encoder_period_recv_ms": {"p50": pct(recv, 50), "p99": pct(recv, 99),
                                   "max": float(recv.max())},
        "plant_publish_late_ms": {"p50": pct(late, 50), "p99": pct(late, 99)},
        "plant_skipped_samples": int(np.sum(np.diff(e["stamp"]) // T_NS - 1)),
        "plant_late_over_period": int(np.sum(late > T_NS / 1e6)),
    }  # fmt: skip


def _commands(rec: dict, e: dict, fig: dict):
    """Each controller tick of the episode matched to its command: ages, latencies, the
    round trip (into ``fig``); the ticks' sample stamps, voltages and episode times."""
    e_stamp, e_pub, e_log = e["stamp"], e["pub"], e["log"]
    st = rec["controller_state"]
    fi = st["fields"]
    # the controller sends the stamp as int ns * 1e-9 (float64, ~0.2 us resolution at
    # today's epoch): form the encoder's the same way and match them exactly
    e_key = e_stamp * 1e-9
    s_key = st["val"][:, fi["stamp"]]
    in_ep = np.isin(s_key, e_key)
    s_stamp = e_stamp[np.searchsorted(e_key, s_key[in_ep])]
    s_u = st["val"][in_ep, fi["u"]]
    s_t = st["val"][in_ep, fi["t"]]

    # the command of each row: the controller publishes it just before it writes the
    # row, rows and commands keep their order, and commands without a row are the 0 V
    # of feedback outages; so each row's command is the next one with its u
    mv = rec["motor_voltage"]
    order = np.argsort(mv["pub"], kind="stable")
    m_pub, m_log, m_u = mv["pub"][order], mv["log"][order], mv["val"][order]
    # the answer to the episode's first sample went out after that sample did
    j = int(np.searchsorted(m_pub, e_pub[0]))
    match = np.full(len(s_u), -1)
    for i, u in enumerate(s_u.tolist()):
        while j < len(m_u) and m_u[j] != u:
            j += 1
        if j == len(m_u):
            break
        match[i] = j
        j += 1
    ok = match >= 0
    j = match[ok]
    age = (m_pub[j] - s_stamp[ok]) / 1e6  # the sample's age when its command went out
    fig["ticks"] = len(s_stamp)
    fig["fresh_pct"] = 100.0 * float(np.mean(age <= T_NS / 1e6))
    fig["sample_age_at_tick_ms"] = {"p50": pct(age, 50), "p99": pct(age, 99)}
    uniq, counts = np.unique(s_stamp, return_counts=True)
    fig["missed_ticks"] = int(len(set(e_stamp.tolist())) - len(uniq))
    fig["doubled_ticks"] = int(np.sum(counts > 1))

    lat_recv = (m_log[j] - s_stamp[ok]) / 1e6
    lat_send = (m_pub[j] - s_stamp[ok]) / 1e6
    fig["matched_commands"] = int(ok.sum())
    fig["latency_ms"] = {
        "p50": pct(lat_recv, 50),
        "p99": pct(lat_recv, 99),
        "max": float(lat_recv.max()),
    }
    fig["latency_send_ms"] = {"p50": pct(lat_send, 50), "p99": pct(lat_send, 99)}
    sent = e_pub[np.searchsorted(e_stamp, s_stamp[ok])]
    trip = (m_log[j] - sent) / 1e6
    fig["round_trip_ms"] = {"p50": pct(trip, 50), "p99": pct(trip, 99), "max": float(trip.max())}
    fig["transport_ms"] = {"p50": pct(lat_recv - lat_send, 50), "p99": pct(lat_recv - lat_send, 99)}
    wait = (m_pub[j] - np.interp(s_stamp[ok], e_stamp, e_log)) / 1e6
    fig["controller_wait_ms"] = {"p50": pct(wait, 50), "p99": pct(wait, 99)}  # received -> sent
    return s_stamp, s_u, s_t


def _truth_figures(rec: dict, run: dict, e: dict, n: int, s_stamp, s_u, s_t) -> dict:
    """Commands applied in time, from plant_truth, and the episode's ITAE against the
    batch simulator's."""
    from theodolite_common import metrics

    fig = {}
    pt = rec["plant_truth"]
    pf = pt["fields"]
    p_t, p_theta, p_u = (pt["val"][:, pf[k]] for k in ("t", "theta", "u_applied"))
    p_k = np.rint(p_t * 1000).astype(np.int64)
    # the last n samples of the episode whose truth starts at t = 0 (episode 1's first)
    starts = np.flatnonzero(p_k == 0)
    start = starts[-1] if len(starts) else 0
    seg = slice(start, start + n)
    p_k, p_theta, p_u = p_k[seg], p_theta[seg], p_u[seg]
    fig["truth_missing"] = int(n - len(np.intersect1d(p_k, np.arange(n))))
    if fig["truth_missing"]:
        # the recorder lost messages (it was starved): no exact ITAE for this run
        print(f"plant_truth lacks {fig['truth_missing']} samples of the episode", file=sys.stderr)
        n = int(np.argmax(p_k != np.arange(len(p_k)))) if len(p_k) else 0
        n = n or len(p_k)
        p_k, p_theta, p_u = p_k[:n], p_theta[:n], p_u[:n]
    # sample index in the episode = position of the stamp among the samples produced
    # (the truth is numbered the same way, also across skips)
    s_idx = np.searchsorted(e["stamp"], s_stamp)
    u_by_k = dict(zip(s_idx.tolist(), s_u.tolist(), strict=True))
    fig["controller_first_t"] = float(s_t.min()) if len(s_t) else math.nan
    in_time = [u_by_k.get(k - 1) == p_u[k] for k in range(1, n)]
    fig["commands_in_time_pct"] = 100.0 * float(np.mean(in_time))

    sc, cand = run["scenario"], run["candidate"]
    h = sc.sample_time
    t = np.arange(n) * h
    ref = sc.reference.series(n, h)
    itae_rt = metrics.itae(t, ref, p_theta, h)
    traces = sc.simulate(duration=n * h, candidates=[cand])
    itae_sim = metrics.itae(traces.t, traces.v[0], traces.theta[0], h)
    fig["itae_realtime"], fig["itae_offline"] = itae_rt, itae_sim
    fig["itae_samples"] = n
    fig["itae_ratio"] = itae_rt / itae_sim
    fig["final_angle_deg"] = float(np.degrees(p_theta[-1]))
    fig["cpu_pct"] = run["cpu"]
    return fig
