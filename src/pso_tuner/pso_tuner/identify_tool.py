"""``theodolite-identify``: fit the plant's parameters to a recording.

    theodolite-identify run -o bags/ident            # the experiment, live, recorded
    theodolite-identify fit bags/ident               # estimates, plant params file, plot

``run`` drives the running graph (or a real axis with the same topics) through the
identification profile of :func:`pso_tuner.identify.experiment_reference`: it switches
the controller to its ``identify`` reference mode (the controller plays the profile on
its own clock, so in lockstep the experiment is exactly repeatable; the mode is
restored afterwards), resets the plant and records encoder, voltages and diagnostics
to a bag. With ``--reference topic`` it publishes the profile on ``reference`` sample
by sample instead, for a controller (a real axis's own) in ``reference_mode`` topic.
``fit`` estimates J, kv, fc, fs, the Stribeck speed, the ripple
amplitude and phase and a constant load from such a bag (pso_tuner.identify says
how), prints each with its bootstrap uncertainty, writes a parameter file the plant
node takes (``--ros-args --params-file``) and plots the encoder against the fitted
plant simulated from the measured state, segment by segment.

Motor constants (kT, ra, ke) and the model units are the bag's (the plant's recorded
parameters) or given with ``--kT/--ra/--ke``. They cannot be fitted from motion data:
every torque of the balance scales with kT/ra, and back-EMF damping kT*ke/ra is
indistinguishable from viscous friction kv.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from theodolite_common.cli import doc_parser

from .identify import FITTED, Fit, Recording, experiment_reference, fit

UNITS = {
    "J": "N*m*s^2/{a}",
    "kv": "N*m*s/{a}",
    "fc": "N*m",
    "fs": "N*m",
    "omega_s": "{a}/s",
    "ripple_amplitude": "N*m",
    "ripple_phase": "rad",
    "load_torque": "N*m",
}


# -- fit ---------------------------------------------------------------------------


def recording_from_bag(path, episode=None):
    """(Recording, the plant's recorded parameters, the episode) of the longest episode
    (or ``episode``). The voltage is the applied one where the bag has it (plant_truth,
    or an ``applied_voltage`` topic), else the command (the fit limits it to U0)."""
    from theodolite_bag.episodes import episodes
    from theodolite_bag.reader import BagError
    from theodolite_bag.streams import load

    rec = load(path)
    if "encoder" not in rec.streams:
        raise BagError(f"{path}: no encoder topic (sensor_msgs/msg/JointState): nothing to fit")
    eps = [e for e in episodes(rec) if e.n > 1]
    if episode is not None:
        eps = [e for e in eps if str(e.index) == str(episode) or e.name == episode]
    if not eps:
        raise BagError(f"{path}: no episode with encoder samples")
    ep = max(eps, key=lambda e: e.n)
    d = ep.data
    if "true_u_applied" in d:
        # plant_truth at sample k+1 holds the voltage applied from k to k+1
        u = np.append(d["true_u_applied"][1:], np.nan)
    elif "applied_voltage" in rec.streams:
        u = _answers(rec, d, "applied_voltage")
    elif "u" in d and np.isfinite(d["u"]).any():
        u = d["u"]  # the command answering sample k, held until k+1
    else:
        raise BagError(f"{path}: no voltage (plant_truth, applied_voltage or motor_voltage)")
    keep = np.isfinite(u)
    keep[-1] = False
    cut = np.flatnonzero(~keep)
    n = int(cut[0]) + 1 if cut.size else len(u)  # up to the first sample without a voltage
    return Recording(d["t"][:n], d["y"][:n], d["omega"][:n], u[:n]), ep.plant_params, ep


def _answers(rec, d: dict, role: str) -> np.ndarray:
    """Per encoder sample, the first message of ``role`` received at or after it (the
    voltage that answers it; a burst of samples takes its answers in order); the fit's
    lag search corrects a recorder that logs the voltage of an interval with the
    sample that ends it."""
    from theodolite_bag.episodes import answer_positions

    enc = rec.streams["encoder"]
    order = np.argsort(enc.cols["stamp_ns"], kind="stable")
    stamps = np.rint(d["stamp"] * 1e9).astype(np.int64)
    pos = np.clip(np.searchsorted(enc.cols["stamp_ns"][order], stamps), 0, len(order) - 1)
    log = enc.log[order][pos]
    v = rec.streams[role]
    at = answer_positions(v.log, log)
    out = np.full(len(log), np.nan)
    ok = at < len(v.log)
    out[ok] = v.cols["value"][at[ok]]
    return out


def _base_config(params: dict, args):
    from theodolite_bag.episodes import plant_config

    values = dict(params)
    for name in ("kT", "ra", "ke"):
        if getattr(args, name) is not None:
            values[name] = getattr(args, name)
    if args.model_units:
        values["model_units"] = args.model_units
    return plant_config(values)


def params_yaml(node: str, result: Fit, base) -> str:
    import yaml

    values = {k: float(result.values[k]) for k in FITTED}
    values["fs"] = max(values["fs"], values["fc"])  # the plant requires fs >= fc
    values.update(model_units=base.model_units, kT=base.kT, ra=base.ra, ke=base.ke)
    return yaml.safe_dump({node: {"ros__parameters": values}}, sort_keys=False)


def report(result: Fit, base, truth: dict | None = None) -> str:
    unit = "deg" if base.model_units == "paper" else "rad"
    counts = result.noise / base.encoder_resolution if base.encoder_resolution else float("nan")
    lines = [
        f"fitted {result.windows} windows of sliding samples, four lengths "
        f"({result.intervals} intervals); torque-balance residual rms "
        f"{result.residual_rms:.3g} N*m; encoder noise {result.noise:.3g} rad "
        f"({counts:.2g} counts); voltage lag {result.lag:+d} sample",
        f"+- is 1 sigma: a block bootstrap over 1 s of the recording ({result.draws} draws) "
        "combined with what the window length changes beyond its noise",
        f"{'parameter':18} {'estimate':>12} {'+-':>10}  unit",
    ]
    for key in FITTED:
        sig = result.sigma.get(key, float("nan"))
        given = key in result.unidentified or (
            key == "ripple_phase" and "ripple_amplitude" in result.unidentified
        )
        shown = "given" if given else f"{sig:10.2g}"
        line = f"{key:18} {result.values[key]:12.6g} {shown:>10}  {UNITS[key].format(a=unit)}"
        if truth and truth.get(key):
            off = 100 * (result.values[key] / truth[key] - 1)
            line += f"   (recorded plant: {truth[key]:.6g}, {off:+.2f} %)"
        lines.append(line)
    for key, why in result.unidentified.items():
        kept = (
            "the plant file takes the cost's minimum, not to be relied on"
            if key == "omega_s"
            else "the plant file keeps the given value"
        )
        lines.append(f"not identifiable: {key}: {why} ({kept})")
    return "\n".join(lines)


def plot_fit(rec: Recording, base, fitted, out: Path, segment: float = 0.2) -> None:
    """Encoder angle and velocity against the fitted plant simulated from the measured
    state at the start of each ``segment`` (multiple shooting), with the voltage."""
    from theodolite_bag.plot import _plt
    from theodolite_common.outputs import replacing
    from theodolite_plant.model import plant_sample

    from .identify import smooth_velocity

    plt = _plt()
    m = fitted.model_per_rad
    c = fitted.coeffs()
    w_est = smooth_velocity(rec.theta, base.sample_time)
    n = len(rec.t)
    step = max(2, int(round(segment / base.sample_time)))
    sim_theta = np.full(n, np.nan)
    sim_omega = np.full(n, np.nan)
    x = np.zeros(2)
    for a in range(0, n - 1, step):
        x[0], x[1] = rec.theta[a] * m, (0.0 if rec.omega[a] == 0.0 else w_est[a] * m)
        for k in range(a, min(a + step, n - 1)):
            plant_sample(x, rec.u[k], rec.t[k], c)
            sim_theta[k + 1], sim_omega[k + 1] = x[0] / m, x[1] / m
    deg = 180.0 / math.pi
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    axes[0].plot(rec.t, rec.theta * deg, lw=0.8, label="encoder")
    axes[0].plot(
        rec.t, sim_theta * deg, lw=0.8, ls="--", label="fitted plant, from each segment's start"
    )
    axes[0].set_ylabel("angle (deg)")
    axes[1].plot(rec.t, rec.omega * deg, lw=0.6, label="encoder")
    axes[1].plot(rec.t, sim_omega * deg, lw=0.6, ls="--", label="fitted plant")
    axes[1].set_ylabel("velocity (deg/s)")
    axes[2].plot(rec.t, rec.u, lw=0.6, color="k")
    axes[2].set_ylabel("applied voltage (V)")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper right")
    axes[0].set_title(
        f"identification: encoder vs the fitted plant ({segment:g} s segments)", fontsize=10
    )
    fig.tight_layout()
    with replacing(out) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def fit_cmd(args) -> int:
    from theodolite_common.outputs import check_file, replacing

    params_out = check_file(args.params_out or Path(Path(args.bag).name + "-plant.yaml"))
    plot_out = check_file(args.plot or Path(Path(args.bag).name + "-fit.png"))
    rec, params, _ep = recording_from_bag(args.bag, args.episode)
    base = _base_config(params, args)
    result = fit(rec, base, window=args.window, seed=args.seed, bootstrap=args.bootstrap)
    try:
        fitted = result.config(base)
    except ValueError as err:  # e.g. a negative friction: the data did not pin it down
        raise ValueError(
            f"the fit gives no valid plant ({err}): the recording does not excite every "
            "parameter; record the identification experiment (theodolite-identify run)"
        ) from None
    truth = {k: params.get(k) for k in FITTED} if args.compare else None
    print(report(result, base, truth))
    with replacing(params_out) as tmp:
        tmp.write_text(params_yaml(args.node, result, base), encoding="utf-8")
    plot_fit(rec, base, fitted, plot_out)
    print(f"parameters: {params_out} (theodolite-plant --ros-args --params-file {params_out})")
    print(f"plot: {plot_out}")
    return 0


# -- run (live) ----------------------------------------------------------------------


def run_cmd(args) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from theodolite_bag.recorder import Recorder
    from theodolite_common.outputs import check_new_dir
    from theodolite_common.spinner import Spinner

    from .live import EpisodeClient, EpisodeError

    out = check_new_dir(args.output)
    ref = experiment_reference(sample_time=args.sample_time, scale=args.scale)
    rclpy.init(args=args.ros_args)
    node = rclpy.create_node("identify")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spin = Spinner(executor, node)
    client = EpisodeClient(node, args.controller, args.plant, timeout=30.0)
    feed = _TopicFeed(node, ref, args.sample_time) if args.reference == "topic" else None
    topics = ["encoder", "motor_voltage", "controller_state", "plant_truth", "reference"]
    recorder = Recorder(node, out, topics)
    spin.start()
    rc = 0
    restore: dict = {}
    try:
        restore = _ready_to_record(client, recorder, node, feed, args)
        if feed is not None:
            feed.start(client.last_episode + 1)
        recorder.start_episode(candidate="identification", gains={})
        ep = client.run(len(ref), timeout=args.timeout, min_fraction=0.9)
        recorder.end_episode(candidate="identification", samples=len(ep.y))
        print(f"recorded {len(ep.y)} samples of the identification profile into {out}")
    except (EpisodeError, KeyboardInterrupt) as err:
        print(f"theodolite-identify: {err or 'interrupted'}", file=sys.stderr)
        rc = 1
    finally:
        if feed is not None:
            feed.stop()
        if restore:
            try:
                # patient: after the episode the loop runs on at lockstep speed, and
                # on a busy machine this process's own queue answered in > 5 s (seen
                # with both cores hogged: the controller left on identify)
                client.set_values("controller", restore, timeout=30.0)
            except EpisodeError as err:
                print(f"theodolite-identify: could not restore {restore}: {err}", file=sys.stderr)
                rc = 1
        spin.stop()
        recorder.close()
        executor.shutdown(2.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return rc


def _ready_to_record(client, recorder, node, feed, args) -> dict:
    """Wait until the graph, the parameters and the recorder are ready; switch the
    controller to the profile (unless it reads the topic). Returns what to restore."""
    from theodolite_bag.recorder import SNAPSHOT_TOPIC

    from .live import EpisodeError

    client.wait_ready(60.0)
    restore: dict = {}
    if feed is None:
        restore = _play_on_controller(client, args.scale)
    else:
        mode = client.get_values("controller", ["reference_mode"])["reference_mode"]
        if mode != "topic":
            raise EpisodeError(
                f"the controller's reference_mode is {mode!r}; --reference topic needs 'topic'"
            )
    recorder.snapshot_parameters()
    # the plant's parameters (motor constants, model units) must precede the episode:
    # a fit without them would run on the defaults, and say nothing
    wait = recorder.SNAPSHOT_TIMEOUT + 2.0
    if not _wait_until(lambda: recorder.stats.get(SNAPSHOT_TOPIC, _NONE).count >= 2, wait):
        raise EpisodeError(
            f"the parameters of {args.plant} and {args.controller} did not reach the bag "
            f"in {wait:g} s"
        )
    # the recorder finds topics on a timer and subscribes then: until it has a
    # message of each loop stream, the episode's first samples may go unrecorded
    # (seen: the first 3-58 samples missing, the fit's profile then out of step)
    streams = ("encoder", "motor_voltage", "controller_state")
    loop = [node.resolve_topic_name(t) for t in streams]
    if not _wait_until(lambda: all(recorder.stats.get(t, _NONE).count for t in loop), 30.0):
        missing = [t for t in loop if not recorder.stats.get(t, _NONE).count]
        raise EpisodeError(f"the recorder got nothing on {', '.join(missing)} in 30 s")
    return restore


def _play_on_controller(client, scale: float) -> dict:
    """Switch the controller to its ``identify`` reference; the settings to restore."""
    from .live import EpisodeError

    names = ["reference_mode", "reference_scale"]
    saved = client.get_values("controller", names)
    if saved["reference_scale"] is None:
        raise EpisodeError(
            "the controller has no reference_scale parameter (not this project's "
            "controller?); run with --reference topic and its reference_mode on the topic"
        )
    ok, why = client.set_values(
        "controller", {"reference_mode": "identify", "reference_scale": float(scale)}
    )
    if not ok:
        raise EpisodeError(f"the controller refused the identify reference: {why}")
    return saved


class _TopicFeed:
    """The profile on ``reference``, one value per encoder sample of the episode, for a
    controller that takes its reference on the topic. Not exactly repeatable: whether a
    reference reaches the controller before the sample it is meant for is a race
    between processes."""

    def __init__(self, node, ref: np.ndarray, sample_time: float):
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        from theodolite_common import qos

        self._msg = Float64
        self._ref, self._h = ref, sample_time
        self._episode: str | None = None
        self._stamp0: int | None = None
        self._pub = node.create_publisher(Float64, "reference", qos.LATCHED)
        node.create_subscription(JointState, "encoder", self._on_encoder, qos.LOOP)

    def start(self, episode: int):
        self._pub.publish(self._msg(data=float(self._ref[0])))
        self._stamp0 = None
        self._episode = str(episode)

    def stop(self):
        self._episode = None

    def _on_encoder(self, msg):
        if self._episode is None or msg.header.frame_id != self._episode:
            return
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self._stamp0 is None:
            self._stamp0 = stamp
        k = int(round((stamp - self._stamp0) * 1e-9 / self._h)) + 1  # the next sample's
        self._pub.publish(self._msg(data=float(self._ref[min(k, len(self._ref) - 1)])))


class _NONE:
    count = 0


def _wait_until(predicate, timeout: float) -> bool:
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not predicate():
        time.sleep(0.05)
    return bool(predicate())


# -- command line --------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = doc_parser("theodolite-identify", __doc__)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run the identification experiment live and record it")
    r.add_argument("-o", "--output", type=Path, required=True, help="bag folder to create")
    r.add_argument("--scale", type=float, default=1.0, help="profile length factor (0.1..10)")
    r.add_argument("--controller", default="controller")
    r.add_argument("--plant", default="plant")
    r.add_argument("--sample-time", type=float, default=0.001)
    r.add_argument(
        "--reference",
        choices=("controller", "topic"),
        default="controller",
        help="controller: this project's controller plays the profile itself (reference_mode "
        "identify, exactly repeatable; restored afterwards); topic: publish it on "
        "`reference` per encoder sample, for a controller in reference_mode topic",
    )
    r.add_argument("--timeout", type=float, default=600.0, help="s of wall time at most")
    r.set_defaults(func=run_cmd)
    f = sub.add_parser("fit", help="fit the plant's parameters to a recorded bag")
    f.add_argument("bag", type=Path)
    f.add_argument("-e", "--episode", help="episode index or name (default: the longest)")
    f.add_argument("--params-out", type=Path, help="plant parameter file (default BAG-plant.yaml)")
    f.add_argument("--plot", type=Path, help="PNG (default BAG-fit.png)")
    f.add_argument("--node", default="plant", help="node name in the parameter file")
    f.add_argument("--kT", type=float, help="torque coefficient (default: the bag's)")
    f.add_argument("--ra", type=float, help="armature resistance (default: the bag's)")
    f.add_argument("--ke", type=float, help="back-EMF coefficient (default: the bag's)")
    f.add_argument("--model-units", choices=("paper", "si"), help="default: the bag's")
    f.add_argument(
        "--window", type=int, default=20, help="half-length M of the fitted windows (samples)"
    )
    f.add_argument("--bootstrap", type=int, default=100, help="bootstrap draws for the +-")
    f.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    f.add_argument(
        "--compare", action="store_true", help="print each estimate against the bag's plant"
    )
    f.set_defaults(func=fit_cmd)
    return p


def main(argv=None) -> int:
    from rclpy.utilities import remove_ros_args

    from theodolite_bag.reader import BagError
    from theodolite_common.cli import one_line
    from theodolite_common.outputs import OutputError

    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser().parse_args(remove_ros_args(["x", *argv])[1:])
    args.ros_args = ["theodolite-identify", *argv]
    if args.command == "run" and not 0.1 <= args.scale <= 10:
        print("theodolite-identify: --scale must be within 0.1..10", file=sys.stderr)
        return 2
    errors = (BagError, OutputError, ValueError)
    return one_line("theodolite-identify", lambda: args.func(args), errors)


if __name__ == "__main__":
    sys.exit(main())
