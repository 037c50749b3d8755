"""Tuning episodes of a recording, each as sample-aligned SI arrays.

Episodes come from the tuner's markers (``episode_start`` .. ``episode_end``) when the
bag has them; otherwise one per plant episode number (the encoder's frame_id, bumped
by every plant reset); otherwise the whole bag is one episode.

Samples are those of the live episode client (pso_tuner.live): the encoder samples of
one plant episode, de-duplicated by stamp (lockstep republishes a sample while it
waits), in stamp order, ``t = stamp - stamp[0]``, ``y`` and ``omega`` from the
encoder (in a bag without the encoder topic, from the encoder reading each plant_truth
row repeats: ``streams.encoder_from_truth``), each joined to

- controller_state and plant_truth by the stamp each row carries (nearest within
  1 us: the stamp travels as float64 seconds); plant_truth of bags recorded before
  its rows carried stamps by sample number (its ``t`` is episode time, k*T),
- applied_voltage, motor_voltage, reference by receive time; where controller_state
  is missing, motor_voltage and reference fill its command and reference.

``ep.notes`` says what an episode lacks, with counts (samples the plant skipped,
samples without a controller_state or plant_truth row); the metrics use the samples
that have every signal, at the nominal sample time.

The TD and ESO states (v1, v2, fh, z1..z3) are in the controller's model units; they
are converted to SI with its ``model_units`` parameter from the bag (default: the
controller's default). ``f_true`` is the ESO's target, the total disturbance, from
plant_truth, the plant's parameters and b0 (theodolite_plant.model.total_disturbance).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from theodolite_common.units import model_per_rad

from .streams import Recording, Stream, node_parameters

PLANT_KEYS = {"kT", "ra", "J"}
CONTROLLER_KEYS = {"b0"}
STAMP_TOLERANCE_NS = 1000
# an encoder stream read from plant_truth rows is logged when their batch went out: at
# most diagnostic_batch samples, or 20 ms idle, after the sample (docs/graph.md)
ROWS_LATE_NS = 1_000_000_000
# controller_state fields in model angle units or their rates (docs/graph.md; y and
# ref are already rad); u0 and s stay in model units
_ANGLE_FIELDS = frozenset({"v1", "v2", "fh", "z1", "z2", "z3"})


@dataclass
class Episode:
    index: int
    name: str
    plant_episode: int | None
    start_ns: int
    end_ns: int
    start_marker: dict | None = None
    end_marker: dict | None = None
    data: dict[str, np.ndarray] = field(default_factory=dict)
    plant_params: dict = field(default_factory=dict)
    controller_params: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        t = self.data.get("t")
        return 0 if t is None else len(t)


# -- episode windows ---------------------------------------------------------------


def _marker_windows(rec: Recording):
    """(start_ns, end_ns, start marker, end marker) from the tuner's markers."""
    out, open_ = [], None
    for m in sorted(rec.markers, key=lambda m: m["log_ns"]):
        label = m.get("label")
        if label == "episode_start":
            if open_ is not None:
                out.append((open_["log_ns"], m["log_ns"], open_, None))
            open_ = m
        elif label == "episode_end" and open_ is not None:
            out.append((open_["log_ns"], m["log_ns"], open_, m))
            open_ = None
    if open_ is not None:
        out.append((open_["log_ns"], rec.end_ns, open_, None))
    return out


def _mode(values: np.ndarray):
    if values.size == 0:
        return None
    uniq, counts = np.unique(values, return_counts=True)
    return int(uniq[np.argmax(counts)])


def windows(rec: Recording) -> list[Episode]:
    """Episodes with their time window and plant episode number, no data yet."""
    enc = rec.streams.get("encoder")
    out = []
    marks = _marker_windows(rec)
    if marks:
        for i, (t0, t1, sm, em) in enumerate(marks):
            plant_ep = (em or {}).get("plant_episode")
            if plant_ep is None and enc is not None:
                inside = (enc.log >= t0) & (enc.log <= t1)
                plant_ep = _mode(enc.cols["episode"][inside])
            name = str(
                sm.get("candidate")
                if sm.get("candidate") is not None
                else f"episode {sm.get('episode', i)}"
            )
            out.append(Episode(i, name, plant_ep, t0, t1, sm, em))
        return out
    if enc is not None and len(enc):
        eps = enc.cols["episode"]
        order = list(dict.fromkeys(eps.tolist()))
        for i, n in enumerate(order):
            logs = enc.log[eps == n]
            out.append(Episode(i, f"plant episode {n}", n, int(logs[0]), int(logs[-1])))
        return out
    return [Episode(0, "whole bag", None, rec.start_ns, rec.end_ns)]


# -- joins -------------------------------------------------------------------------


def _nearest(sorted_keys: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Index into (non-empty) ``sorted_keys`` of the element nearest to each of ``keys``."""
    n = len(sorted_keys)
    if n == 1:
        return np.zeros(len(keys), dtype=np.int64)
    pos = np.clip(np.searchsorted(sorted_keys, keys), 1, n - 1)
    left = pos - 1
    take_left = np.abs(keys - sorted_keys[left]) <= np.abs(sorted_keys[pos] - keys)
    return np.where(take_left, left, pos)


def _first_unique(keys: np.ndarray, idx: np.ndarray):
    """Sorted unique ``keys[idx]`` and, for each, its first row (rows are in log order)."""
    uniq, first = np.unique(keys[idx], return_index=True)
    return uniq, idx[first]


def _segments(t: np.ndarray, h: float) -> list[np.ndarray]:
    """Row ranges of a stream whose episode time ``t`` restarts at every reset."""
    if t.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(t) < -0.5 * h) + 1
    bounds = np.concatenate(([0], cuts, [t.size]))
    return [np.arange(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _join_truth(truth: Stream, enc_log: np.ndarray, stamp_ns: np.ndarray, h: float):
    """Rows of plant_truth for each encoder sample (-1 where none)."""
    t = truth.cols.get("t")
    out = np.full(len(stamp_ns), -1)
    if not len(stamp_ns):
        return out
    if "stamp" in truth.cols:
        return _join_by_stamp(truth.cols["stamp"], np.arange(len(truth)), stamp_ns)
    if t is None:
        return out
    lo, hi = enc_log[0], enc_log[-1]
    best, overlap = None, -1
    for seg in _segments(t, h):
        a, b = truth.log[seg[0]], truth.log[seg[-1]]
        ov = min(b, hi) - max(a, lo)
        if ov > overlap:
            best, overlap = seg, ov
    if best is None or overlap < 0:
        return out
    k_truth = np.rint(t[best] / h).astype(np.int64)
    uniq, rows = _first_unique(k_truth, np.arange(len(best)))
    rows = best[rows]
    # the truth row published with the first encoder sample fixes the sample offset
    first = best[_nearest(truth.log[best], np.array([enc_log[0]]))[0]]
    k0 = int(np.rint(t[first] / h))
    k_enc = np.rint((stamp_ns - stamp_ns[0]) * 1e-9 / h).astype(np.int64) + k0
    pos = np.clip(np.searchsorted(uniq, k_enc), 0, len(uniq) - 1)
    hit = uniq[pos] == k_enc
    out[hit] = rows[pos[hit]]
    return out


def _join_by_stamp(stamp_s: np.ndarray, candidates: np.ndarray, stamp_ns: np.ndarray):
    """Row (among ``candidates``, the first of equal stamps) whose ``stamp_s`` (float64
    seconds) is the sample stamp ``stamp_ns``, or -1. Float64 seconds of a wall-clock
    stamp are a few hundred ns off its integer, so the match allows
    ``STAMP_TOLERANCE_NS``, far below a sample period."""
    out = np.full(len(stamp_ns), -1)
    if not len(candidates) or not len(stamp_ns):
        return out
    keys = np.rint(stamp_s[candidates] * 1e9).astype(np.int64)
    uniq, first = np.unique(keys, return_index=True)
    near = _nearest(uniq, stamp_ns)
    ok = np.abs(uniq[near] - stamp_ns) <= STAMP_TOLERANCE_NS
    out[ok] = candidates[first[near[ok]]]
    return out


def _take(col: np.ndarray, rows: np.ndarray) -> np.ndarray:
    out = np.full(len(rows), np.nan)
    ok = rows >= 0
    out[ok] = col[rows[ok]]
    return out


def answer_positions(answer_log: np.ndarray, log: np.ndarray) -> np.ndarray:
    """Per sample (receive times ``log``, in order), the index of the first answer
    received at or after it. Samples that arrived in one burst (equal receive times)
    were answered one after the other: each takes the answer after its
    predecessor's (by receive time alone the whole burst would take the first; 5 % of
    a jittered realtime recording's voltages were paired one sample early so)."""
    pos = np.searchsorted(answer_log, log, side="left")
    for i in np.flatnonzero(np.diff(log) == 0) + 1:
        pos[i] = max(pos[i], pos[i - 1] + 1)
    return pos


def _by_log(stream: Stream | None, log: np.ndarray, how: str) -> np.ndarray | None:
    """Value of a Float64 stream at each receive time: ``last`` message at or before
    (held values like the reference), ``next`` at or after (an answer), ``nearest``."""
    if stream is None or not len(stream):
        return None
    v = stream.cols["value"]
    if how == "last":
        pos = np.searchsorted(stream.log, log, side="right") - 1
        return v[np.clip(pos, 0, len(v) - 1)]  # before the first message: the first
    if how == "next":
        pos = answer_positions(stream.log, log)
        out = np.full(len(log), np.nan)
        ok = pos < len(v)
        out[ok] = v[pos[ok]]
        return out
    return v[_nearest(stream.log, log)]


# -- parameters ------------------------------------------------------------------


def _controller_defaults() -> dict:
    """The controller's own defaults of the parameters a bag may not have recorded."""
    from adrc_controller.config import SCHEMA

    return {name: SCHEMA.specs[name].default for name in ("model_units", "b0")}


def plant_config(params: dict):
    """PlantConfig from the plant's recorded parameters (defaults for the rest)."""
    from dataclasses import fields

    from theodolite_plant.config import PlantConfig

    names = {f.name for f in fields(PlantConfig)}
    return PlantConfig(**{k: v for k, v in params.items() if k in names})


def _true_disturbance(ep: Episode, truth_cols: dict, ctrl: dict) -> np.ndarray | None:
    """The ESO's target f (rad/s^2) from ground truth, the plant's config and b0."""
    try:
        from theodolite_plant.model import total_disturbance

        cfg = plant_config(ep.plant_params)
    except Exception as err:  # noqa: BLE001 (a plot without this curve, and a note)
        ep.notes.append(f"no true disturbance: {err}")
        return None
    # b0 acts in the controller's units; total_disturbance works in the plant's
    b0 = float(ctrl["b0"]) * cfg.model_per_rad / model_per_rad(ctrl["model_units"])
    f = total_disturbance(truth_cols, cfg, b0)
    return np.asarray(f, dtype=float) / cfg.model_per_rad


def sample_time(ep: Episode) -> float:
    """The plant's sample time, or the plant's default where its parameters are unusable."""
    from theodolite_plant.config import SAMPLE_TIME

    try:
        return float(plant_config(ep.plant_params).sample_time)
    except Exception:  # noqa: BLE001
        return SAMPLE_TIME


# -- one episode's data ------------------------------------------------------------


@dataclass
class _Samples:
    """An episode's samples: ``d`` the signals so far, ``log`` each sample's receive
    time, ``stamp_ns`` its integer stamp where the encoder gives it, ``cs_rows`` its
    controller_state row (-1 where none)."""

    d: dict[str, np.ndarray]
    log: np.ndarray
    stamp_ns: np.ndarray | None
    cs_rows: np.ndarray


def _sample_limit(ep: Episode) -> int | None:
    """The sample count the tuner's end marker gives the episode, if any."""
    if not ep.end_marker:
        return None
    limit = ep.end_marker.get("samples", ep.end_marker.get("n_samples"))
    return None if limit is None else int(limit)


def _encoder_samples(
    enc: Stream, cs: Stream | None, ep: Episode, limit, late_ns: int = 0
) -> _Samples | None:
    """The episode's encoder samples, de-duplicated by stamp, joined to
    controller_state by stamp; None if the window has none. ``late_ns``: how much
    later than its window a sample of this episode may be logged (rows of a batch)."""
    late_ns = late_ns if ep.plant_episode is not None else 0
    mask = (enc.log >= ep.start_ns) & (enc.log <= ep.end_ns + late_ns)
    if ep.plant_episode is not None:
        mask &= enc.cols["episode"] == ep.plant_episode
    stamps, rows = _first_unique(enc.cols["stamp_ns"], np.flatnonzero(mask))
    if limit is not None:
        stamps, rows = stamps[:limit], rows[:limit]
    if not len(rows):
        return None
    log = enc.log[rows]
    d = {
        "stamp": stamps * 1e-9,
        "t": (stamps - stamps[0]) * 1e-9,
        "y": enc.cols["position"][rows],
        "omega": enc.cols["velocity"][rows],
        "effort": enc.cols["effort"][rows],
    }
    cs_rows = np.full(len(rows), -1)
    if cs is not None and "stamp" in cs.cols:
        # the controller answers after the sample arrives: look a little past it
        in_window = np.flatnonzero(
            (cs.log >= log[0] - 50_000_000) & (cs.log <= log[-1] + 500_000_000)
        )
        if in_window.size:
            cs_rows = _join_by_stamp(cs.cols["stamp"], in_window, stamps)
    return _Samples(d, log, stamps, cs_rows)


def _state_samples(cs: Stream, ep: Episode, limit) -> _Samples | None:
    """Without an encoder: the episode's controller_state rows are its samples."""
    in_window = np.flatnonzero((cs.log >= ep.start_ns) & (cs.log <= ep.end_ns))
    key = cs.cols.get("stamp", cs.cols.get("t"))
    if key is not None:
        _, cs_rows = _first_unique(key, in_window)
    else:
        cs_rows = in_window
    if limit is not None:
        cs_rows = cs_rows[:limit]
    if not len(cs_rows):
        return None
    log = cs.log[cs_rows]
    tt = cs.cols.get("t")
    d = {
        "t": tt[cs_rows] - tt[cs_rows][0] if tt is not None else (log - log[0]) * 1e-9,
        "y": cs.cols["y"][cs_rows] if "y" in cs.cols else np.full(len(log), np.nan),
    }
    if "stamp" in cs.cols:
        d["stamp"] = cs.cols["stamp"][cs_rows]
    return _Samples(d, log, None, cs_rows)


def _add_controller_state(d: dict, cs: Stream | None, cs_rows: np.ndarray, mpr: float):
    """controller_state's fields per sample, TD and ESO states in SI; its y, t and
    stamp as ``controller_*``."""
    if cs is None or not (cs_rows >= 0).any():
        return
    for name, col in cs.cols.items():
        value = _take(col, cs_rows)
        if name in _ANGLE_FIELDS:
            value = value / mpr
        d[name if name not in ("y", "t", "stamp") else f"controller_{name}"] = value


def _add_commands(d: dict, rec: Recording, log: np.ndarray):
    """Reference and voltages by receive time; where controller_state is missing, the
    streams that carry the same values fill in."""
    _fill_gaps(d, "ref", _by_log(rec.streams.get("reference"), log, "last"))
    mv = _by_log(rec.streams.get("motor_voltage"), log, "next")
    _fill_gaps(d, "u_cmd", mv)
    _fill_gaps(d, "u", mv)
    applied = _by_log(rec.streams.get("applied_voltage"), log, "nearest")
    if applied is not None:
        d["applied_voltage"] = applied


def _add_truth(d: dict, truth: Stream, ep: Episode, s: _Samples, h: float, ctrl: dict):
    """plant_truth per sample as ``true_*``, and the true disturbance ``f_true``."""
    stamp_ns = s.stamp_ns
    if stamp_ns is None:
        stamp_ns = np.rint(d["stamp"] * 1e9).astype(np.int64)
    t_rows = _join_truth(truth, s.log, stamp_ns, h)
    if not (t_rows >= 0).any():
        return
    tc = {name: _take(col, t_rows) for name, col in truth.cols.items()}
    for name, value in tc.items():
        d[f"true_{name}"] = value
    needed = {"omega", "u_applied", "T_friction", "T_ripple", "T_load"}
    if needed <= tc.keys():
        f = _true_disturbance(ep, tc, ctrl)
        if f is not None:
            d["f_true"] = f


def fill(rec: Recording, ep: Episode, prefix: str = "") -> Episode:
    """Compute ``ep.data`` (see the module docstring)."""
    ep.plant_params = node_parameters(rec, PLANT_KEYS, ep.start_ns, prefix)
    ep.controller_params = node_parameters(rec, CONTROLLER_KEYS, ep.start_ns, prefix)
    ctrl = {**_controller_defaults(), **ep.controller_params}
    h = sample_time(ep)
    enc = rec.streams.get("encoder")
    cs = rec.streams.get("controller_state")
    limit = _sample_limit(ep)
    if enc is not None and len(enc):
        late = ROWS_LATE_NS if "encoder" in rec.derived else 0
        samples = _encoder_samples(enc, cs, ep, limit, late)
    elif cs is not None and len(cs):
        samples = _state_samples(cs, ep, limit)
    else:
        ep.notes.append("no encoder or controller_state samples")
        return ep
    if samples is None:
        return ep
    d = samples.d
    _add_controller_state(d, cs, samples.cs_rows, model_per_rad(ctrl["model_units"]))
    _add_commands(d, rec, samples.log)
    truth = rec.streams.get("plant_truth")
    if truth is not None and "stamp" in d:
        _add_truth(d, truth, ep, samples, h, ctrl)
    ep.data = d
    ep.notes.extend(_missing(d, h, cs is not None, truth is not None))
    return ep


def _fill_gaps(d: dict, key: str, values: np.ndarray | None) -> None:
    if values is None:
        d.setdefault(key, np.full(len(d["t"]), np.nan))
        return
    if key not in d:
        d[key] = values
        return
    gap = np.isnan(d[key])
    d[key][gap] = values[gap]


def _missing(d: dict, h: float, has_cs: bool, has_truth: bool) -> list[str]:
    """What an episode lacks, with counts: samples the plant skipped (a gap in the
    stamps) and samples without a controller_state or plant_truth row."""
    n = len(d["t"])
    out = []
    if n > 1:
        expected = int(round(float(d["t"][-1]) / h)) + 1
        if expected > n:
            out.append(f"{expected - n} of {expected} samples missing (gaps in the stamps)")
    for name, present, key in (
        ("controller_state", has_cs, "z3"),
        ("plant_truth", has_truth, "true_omega"),
    ):
        if not present:
            continue
        if key not in d:
            out.append(f"no {name} row for any of the {n} samples")
        elif (lost := int(np.isnan(d[key]).sum())) > 0:
            out.append(f"no {name} row for {lost} of {n} samples")
    return out


def episodes(rec: Recording, prefix: str = "") -> list[Episode]:
    return [fill(rec, ep, prefix) for ep in windows(rec)]


def episode_metrics(ep: Episode) -> dict:
    """The offline simulator's metrics for one episode, computed as the tuner does."""
    from theodolite_common import metrics

    d = ep.data
    keys = ("t", "ref", "y", "u_cmd", "omega")
    for key in keys:
        if key not in d:
            raise ValueError(f"episode {ep.index}: no {key} samples")
    # score the samples that have every signal; the sum of ITAE runs over those at the
    # nominal sample time, so a gap costs its samples and nothing else
    ok = np.logical_and.reduce([np.isfinite(d[k]) for k in keys])
    if ok.sum() < 2:
        missing = [k for k in keys if not np.isfinite(d[k]).any()]
        raise ValueError(
            f"episode {ep.index}: fewer than two samples with every signal"
            + (f" (no {', '.join(missing)})" if missing else "")
        )
    t, ref, y, u_cmd, omega = (d[k][ok] for k in keys)
    return metrics.episode_metrics(t, ref, y, u_cmd, omega, h=sample_time(ep))
