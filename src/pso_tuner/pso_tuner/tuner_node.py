"""Node ``tuner``: tunes the live controller through its parameter services and
records every run to MCAP (docs/graph.md "Episode protocol").

Modes: ``offline`` (default) runs PSO on the batch simulator, then confirms the best
candidates with live episodes; ``online`` makes every fitness evaluation a live
episode (small swarms; deterministic in lockstep). Each live episode: set the gains
atomically (a refusal is logged and scores as failed), reset the plant (the
controller follows the plant's episode number), run the scenario's reference,
record it, score it with the simulator's metric code. At the end: the before/after
summary (``summary.json``), a plot (``before_after.png``) and the tuned gains as a
ROS parameter file (``tuned.yaml``, for ``--ros-args --params-file``), all in the bag
folder.
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading
import traceback
from datetime import datetime
from pathlib import Path

import numpy as np
import rclpy
import yaml
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node

from adrc_controller.config import SCHEMA as CONTROLLER_SCHEMA
from theodolite_common import node_main
from theodolite_common.ros_params import ParameterGuard
from theodolite_common.schema import ParamSpec, Schema
from theodolite_common.units import DEG_PER_RAD

from . import metrics, pso, scenario
from .live import Episode, EpisodeClient, EpisodeError, parameter
from .recorder import Recorder

SCHEMA = Schema(
    [
        ParamSpec(
            "mode",
            "offline",
            "offline: PSO on the batch simulator, then live "
            "confirmation; online: every evaluation a live episode",
            "",
            choices=("offline", "online"),
        ),
        ParamSpec("scenario", "S4", "scenario name (S1..S4) or path to a scenario TOML", ""),
        ParamSpec("candidate", "", "scenario candidate to tune (default: its [pso] tune)", ""),
        ParamSpec("iterations", 40, "PSO iterations G", "", lo=1, hi=100000, integer=True),
        ParamSpec("particles", 30, "PSO swarm size m", "", lo=1, hi=10000, integer=True),
        ParamSpec("seed", 1, "PSO random seed", "", lo=0, hi=2**62, integer=True),
        ParamSpec(
            "episode_duration",
            5.0,
            "length of one tuning episode",
            "s",
            lo=0.0,
            lo_open=True,
            hi=3600.0,
        ),
        ParamSpec(
            "confirm",
            3,
            "offline mode: best candidates confirmed live",
            "",
            lo=1,
            hi=100,
            integer=True,
        ),
        ParamSpec("bag", "", "bag folder to record to ('' = bags/tune-DATE)", ""),
        ParamSpec("record", True, "record every episode to the bag", ""),
        ParamSpec("controller", "controller", "name of the controller node", ""),
        ParamSpec("plant", "plant", "name of the plant node", ""),
        ParamSpec("autostart", True, "start tuning once the graph is up", ""),
        ParamSpec("exit_when_done", False, "shut down after one tuning run", ""),
    ]
)

#: topics every tuning bag holds (relative names resolve like the node's own)
RECORDED = (
    "encoder",
    "motor_voltage",
    "reference",
    "controller_state",
    "plant_truth",
    "/clock",
)


def controller_values(cfg, reference: scenario.Reference) -> dict:
    """The controller parameters of a scenario candidate, reference profile included."""
    values = {
        k: v for k, v in dataclasses.asdict(cfg).items() if not CONTROLLER_SCHEMA.specs[k].read_only
    }  # fixed at node start
    values.update(
        reference_mode=reference.mode,
        reference_target=reference.target,
        reference_rate=reference.rate,
    )
    return values


def tuned_yaml(node_name: str, values: dict) -> str:
    return yaml.safe_dump({node_name: {"ros__parameters": values}}, sort_keys=False)


class Tuner(Node):
    def __init__(self, **kwargs):
        super().__init__("tuner", **kwargs)
        self.guard = ParameterGuard(self, SCHEMA, dict, lambda *_: None)
        p = self.guard.values
        self.client = EpisodeClient(self, p["controller"], p["plant"])
        self._plant_params = self.create_client(
            SetParametersAtomically, f"{p['plant']}/set_parameters_atomically"
        )
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        self.bag = Path(p["bag"] or f"bags/tune-{stamp}")
        self.recorder = Recorder(self, self.bag, RECORDED) if p["record"] else None
        self.result: dict | None = None
        self._worker = threading.Thread(target=self._run, daemon=True)
        if p["autostart"]:
            self._worker.start()

    # --- one live episode ------------------------------------------------------------
    def episode(self, label: str, values: dict, n: int) -> tuple[Episode | None, dict]:
        ok, reason = self.client.set_gains(values)
        if not ok:
            self.get_logger().warning(f"{label}: controller refused the gains: {reason}")
            return None, {"itae": math.inf, "refused": reason}
        if self.recorder:
            self.recorder.start_episode(candidate=label, gains=values)
        ep = self.client.run(n)
        m = metrics.episode_metrics(ep.t, ep.state["ref"], ep.y, ep.state["u_cmd"], ep.omega)
        if self.recorder:
            self.recorder.end_episode(
                candidate=label, itae=m["itae"], plant_episode=ep.episode, samples=n
            )
        return ep, m

    def _set_plant(self, values: dict):
        req = SetParametersAtomically.Request(
            parameters=[parameter(k, v) for k, v in values.items()]
        )
        res = self.client._call(self._plant_params, req).result  # noqa: SLF001
        if not res.successful:
            raise EpisodeError(f"plant refused {values}: {res.reason}")

    # --- the tuning run (worker thread) -----------------------------------------------
    def _run(self):
        try:
            self.result = self.tune()
        except Exception as err:  # noqa: BLE001 (reported, then the node ends)
            self.get_logger().error(f"tuning failed: {err}\n{traceback.format_exc()}")
            self.result = {"error": str(err)}
        finally:
            if self.guard.values["exit_when_done"]:
                rclpy.try_shutdown(context=self.context)

    def tune(self) -> dict:
        p = self.guard.values
        log = self.get_logger()
        sc = scenario.load(p["scenario"])
        key = p["candidate"] or sc.pso_tune or sc.candidates[0].key
        base = sc.candidate(key).controller
        T = sc.sample_time
        n = int(round(p["episode_duration"] / T))
        # episode_samples: in lockstep the plant holds after each episode, so nothing
        # runs (or is recorded) between episodes
        self._set_plant(
            {
                "model_units": sc.plant.model_units,
                "friction": sc.plant.friction,
                "U0": sc.plant.U0,
                "initial_angle": sc.reference.initial,
                "episode_samples": n,
            }
        )
        settings = (sc.pso or pso.PSOSettings()).replace(
            iterations=p["iterations"], particles=p["particles"], seed=p["seed"]
        )
        names = settings.parameters
        log.info(
            f"scenario {sc.id}, candidate {key}: tuning {names} over "
            f"{p['episode_duration']:g} s episodes ({p['mode']})"
        )

        def values_of(position) -> dict:
            cfg = base.replace(**dict(zip(names, map(float, position), strict=True)))
            return controller_values(cfg, sc.reference)

        before_values = controller_values(base, sc.reference)
        before_ep, before = self.episode("before", before_values, n)
        log.info(f"before: ITAE {before['itae']:.6g} rad*s^2")

        if p["mode"] == "offline":
            ref = sc.reference.series(n, T)
            res = pso.tune(sc.plant, base, ref, settings, initial_angle=sc.reference.initial)
            log.info(
                f"offline PSO: {settings.iterations} x {settings.particles} episodes "
                f"in {res.wall_time:.2f} s, best simulated ITAE {res.best_fitness:.6g}"
            )
            flat_f = res.fitness.reshape(-1)
            flat_x = res.positions.reshape(-1, len(names))
            order = np.argsort(flat_f, kind="stable")
            picks, seen = [], set()
            for j in order:
                k = tuple(np.round(flat_x[j], 9))
                if k not in seen and math.isfinite(flat_f[j]):
                    seen.add(k)
                    picks.append((flat_x[j], flat_f[j]))
                if len(picks) == p["confirm"]:
                    break
            trials = []
            for i, (x, simulated) in enumerate(picks):
                _, m = self.episode(f"confirm {i}", values_of(x), n)
                gains = ", ".join(f"{k}={v:.4f}" for k, v in zip(names, x, strict=True))
                log.info(
                    f"confirm {i}: {gains}: live ITAE {m['itae']:.6g}, simulated {simulated:.6g}"
                )
                trials.append((m["itae"], i, x))
            best_x = min(trials, key=lambda tr: (tr[0], tr[1]))[2]
            history = res.history
        else:
            count = [0]

            def live_fitness(pos):
                out = np.empty(pos.shape[0])
                for i, x in enumerate(pos):
                    _, m = self.episode(f"online {count[0]}", values_of(x), n)
                    count[0] += 1
                    out[i] = m["itae"]
                return out

            res = pso.minimize(live_fitness, settings, progress=False, desc="online PSO")
            best_x = res.best
            history = res.history
            log.info(f"online PSO: {count[0]} live episodes, best ITAE {res.best_fitness:.6g}")

        after_values = values_of(best_x)
        after_ep, after = self.episode("after", after_values, n)
        tuned = {k: after_values[k] for k in names}
        log.info(f"after: ITAE {after['itae']:.6g} rad*s^2 with {tuned}")
        return self._write(sc, key, before_ep, before, after_ep, after, tuned, history)

    def _write(self, sc, key, before_ep, before, after_ep, after, tuned, history) -> dict:
        self.bag.mkdir(parents=True, exist_ok=True)
        summary = {
            "scenario": sc.id,
            "candidate": key,
            "tuned": tuned,
            "pso_history": [float(h) for h in history],
            "before": {"metrics": metrics.in_degrees(before)},
            "after": {"metrics": metrics.in_degrees(after)},
        }
        (self.bag / "summary.json").write_text(json.dumps(summary, indent=2))
        (self.bag / "tuned.yaml").write_text(tuned_yaml(self.guard.values["controller"], tuned))
        if before_ep is not None and after_ep is not None:
            plot_before_after(before_ep, after_ep, self.bag / "before_after.png", sc.id)
        self.get_logger().info(f"wrote {self.bag}/summary.json, tuned.yaml, before_after.png")
        return summary

    def shutdown(self):
        if self.recorder:
            self.recorder.close()


def plot_before_after(before: Episode, after: Episode, path: Path, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ep, name in ((before, "before"), (after, "after")):
        ax[0].plot(ep.t, ep.y * DEG_PER_RAD, label=name)
        ax[1].plot(ep.t, ep.state["u_cmd"], label=name)
    ax[0].plot(before.t, before.state["ref"] * DEG_PER_RAD, "k--", lw=0.8, label="reference")
    ax[0].set_ylabel("angle (deg)")
    ax[1].set_ylabel("commanded voltage (V)")
    ax[1].set_xlabel("time (s)")
    ax[0].set_title(f"{title}: before and after tuning (live episodes)")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(args=None):
    return node_main.run(Tuner, args, executor_factory=lambda: MultiThreadedExecutor(2))
