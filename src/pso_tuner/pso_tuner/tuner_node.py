"""Node ``tuner``: tunes the live controller through its parameter services and
records every run to MCAP (docs/graph.md "Episode protocol").

Modes: ``offline`` (default) runs the optimiser ``method`` names (the portfolio unless
told) on the batch simulator, then confirms the best candidates with live episodes;
``online`` makes every fitness evaluation of the paper's PSO a live episode (small
swarms; deterministic in lockstep). Each live episode: set the gains atomically (a
refusal is logged and scores as failed), reset the plant (the controller follows the
plant's episode number), run the scenario's reference, record it, score it with the
simulator's metric code. At the end: the before/after
summary (``summary.json``), a plot (``before_after.png``) and the tuned gains as a
ROS parameter file (``tuned.yaml``, for ``--ros-args --params-file``), all in the bag
folder.

What it changes it puts back: before the first change it reads the controller's
settings and the plant's episode settings, and it restores them all if the run
fails or the node is stopped (Ctrl-C, SIGTERM) mid-run; after a run that completes
the controller keeps the tuned ("after") settings and the plant runs on again
(``episode_samples`` back). A scenario that does not load stops the node before it
has created anything (one line, exit status 2); a run that fails ends with exit
status 1 when ``exit_when_done`` is set.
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
import yaml
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node

from adrc_controller.config import SCHEMA as CONTROLLER_SCHEMA
from theodolite_bag.recorder import Recorder
from theodolite_common import metrics, node_main
from theodolite_common.ros_params import ParameterGuard
from theodolite_common.schema import ParameterError, ParamSpec, Schema

from . import optimizers, portfolio, pso, scenario, tuning
from .live import Episode, EpisodeClient, EpisodeError
from .settings import OptimizerSettings

GRAPH_TIMEOUT = 120.0  # s the tuner waits at start for the plant's and controller's topics

SCHEMA = Schema(
    [
        ParamSpec(
            "mode",
            "offline",
            "offline: the optimiser on the batch simulator, then "
            "live confirmation; online: the paper's PSO, every evaluation a live episode",
            "",
            choices=("offline", "online"),
        ),
        ParamSpec("scenario", "S4", "scenario name (S1..S4) or path to a scenario TOML", ""),
        ParamSpec("candidate", "", "scenario candidate to tune (default: its [pso] tune)", ""),
        ParamSpec("iterations", 40, "generations G", "", lo=1, hi=100000, integer=True),
        ParamSpec("particles", 30, "candidates m per generation", "", lo=1, hi=10000, integer=True),
        ParamSpec("seed", 1, "optimiser random seed", "", lo=0, hi=2**62, integer=True),
        ParamSpec(
            "method",
            "",
            "offline optimiser on the iterations x particles budget: portfolio (DE "
            "restarts and a polish, the default), pso (the paper's), de (scipy's "
            "differential evolution); '' = the scenario's [tuning] method (its default: "
            "portfolio)",
            "",
            choices=("", *optimizers.METHODS),
        ),
        ParamSpec(
            "scheduler",
            "",
            "Dask scheduler address (tcp://host:8786) to spread a robust campaign's "
            "candidate x variation batches over; '' = in this process",
            "",
        ),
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
        ParamSpec(
            "min_fraction",
            0.98,
            "share of an episode's samples that must arrive for it to count (on the wall "
            "clock a loaded machine loses a few; lockstep loses none)",
            "",
            lo=0.5,
            hi=1.0,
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


REFERENCE = ("reference_mode", "reference_target", "reference_rate", "reference_scale")


def tuned_settings(cfg) -> dict:
    """Every setting of a controller config but its reference profile: what a params
    file must hold to run that controller (law, units, ESO kind, gains, limits), not
    only what was tuned, so that it does not depend on the defaults of the day."""
    return {k: v for k, v in dataclasses.asdict(cfg).items() if k not in REFERENCE}


def tuned_yaml(node_name: str, values: dict, comment: str = "") -> str:
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    return head + yaml.safe_dump({node_name: {"ros__parameters": values}}, sort_keys=False)


#: the plant settings a run changes (tune() sets them from the scenario)
PLANT_SETTINGS = ("model_units", "friction", "U0", "initial_angle", "episode_samples")
RESTORE_TIMEOUT = 5.0  # s: each restoring service call, on the way out


def load_scenario(name: str, candidate: str):
    """The scenario and the key of the candidate to tune; ParameterError (one line)
    for whatever makes them unusable: no such file or name, malformed TOML, no such
    candidate."""
    try:
        sc = scenario.load(name)
        key = candidate or sc.pso_tune or sc.candidates[0].key
        sc.candidate(key)
    except (OSError, ValueError, KeyError, TypeError, IndexError) as err:
        why = err.args[0] if isinstance(err, KeyError) and err.args else err
        raise ParameterError(f"scenario {name!r}: {why}") from None
    return sc, key


class Tuner(Node):
    def __init__(self, **kwargs):
        super().__init__("tuner", **kwargs)
        self.guard = ParameterGuard(self, SCHEMA, dict, lambda *_: None)
        p = self.guard.values
        load_scenario(p["scenario"], p["candidate"])  # before a bag folder exists
        # patient, as identify's: on a busy 2-core machine a lockstep episode's services
        # answered in more than 10 s (the client's default)
        self.client = EpisodeClient(self, p["controller"], p["plant"], timeout=30.0)
        self._plant_params = self.create_client(
            SetParametersAtomically, f"{p['plant']}/set_parameters_atomically"
        )
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        self.bag = Path(p["bag"] or f"bags/tune-{stamp}")
        self.recorder = Recorder(self, self.bag, RECORDED) if p["record"] else None
        self.result: dict | None = None
        self.exit_status = 0  # of the process, when node_main.run ends it
        self.restored: dict | None = None  # what the last restore put back (tests, logs)
        self._saved: dict[str, dict] = {}  # node -> its values before this run changed them
        # held by whoever changes the controller or the plant: the worker's changes and
        # the restore on the way out never interleave
        self._changes = threading.Lock()
        self._stopping = threading.Event()
        self._worker = threading.Thread(target=self._run, daemon=True)
        if p["autostart"]:
            self._worker.start()

    # --- one live episode ------------------------------------------------------------
    def episode(
        self, label: str, values: dict, n: int, sample_time: float
    ) -> tuple[Episode | None, dict]:
        with self._changes:
            if self._stopping.is_set():
                raise EpisodeError("stopped")
            self._save("controller", values)
            ok, reason = self.client.set_gains(values)
        if not ok:
            self.get_logger().warning(f"{label}: controller refused the gains: {reason}")
            return None, {"itae": math.inf, "refused": reason}
        if self.recorder:
            self.recorder.start_episode(candidate=label, gains=values)
        ep = self.client.run(
            n, min_fraction=self.guard.values["min_fraction"], sample_time=sample_time
        )
        missing = n - len(ep.stamp)
        if missing:
            self.get_logger().warning(
                f"{label}: {missing} of {n} samples missing (skipped by a plant that fell "
                "behind, or not answered in time); scored on the rest"
            )
        m = metrics.episode_metrics(
            ep.t, ep.state["ref"], ep.y, ep.state["u_cmd"], ep.omega, h=sample_time
        )
        if self.recorder:
            self.recorder.end_episode(
                candidate=label,
                itae=m["itae"],
                plant_episode=ep.episode,
                samples=n,
                missing=missing,
            )
        return ep, m

    def _set_plant(self, values: dict, timeout: float | None = None):
        ok, reason = self.client.set_values("plant", values, timeout)
        if not ok:
            raise EpisodeError(f"plant refused {values}: {reason}")

    def _save(self, which: str, values: dict):
        """Remember the current values of what is about to change (once a run)."""
        saved = self._saved.setdefault(which, {})
        missing = [k for k in values if k not in saved]
        if missing:
            saved.update(self.client.get_values(which, missing))

    def restore(self, which=("controller", "plant")) -> dict:
        """Put back what this run changed on the controller and the plant; what was
        restored, per node. Failures are logged: the node is on its way out."""
        done = {}
        with self._changes:
            for name in which:
                values = self._saved.pop(name, None)
                if not values:
                    continue
                try:
                    ok, reason = self.client.set_values(name, values, RESTORE_TIMEOUT)
                    if not ok:
                        raise EpisodeError(reason)
                except EpisodeError as err:
                    self.get_logger().error(f"could not restore the {name}'s settings: {err}")
                    continue
                done[name] = values
                self.get_logger().info(f"restored the {name}'s settings from before the run")
        self.restored = {**(self.restored or {}), **done}
        return done

    # --- the tuning run (worker thread) -----------------------------------------------
    def _run(self):
        try:
            # plant and controller may come up after the tuner (three terminals, or a
            # busy machine starting three processes at once): wait for them here, once,
            # longer than a single call waits
            self.client.wait_ready(GRAPH_TIMEOUT)
            if self.recorder and (short := self.recorder.wait_matched(10.0)):
                self.get_logger().warning(f"recording before {', '.join(short)} matched")
            result = self.tune()
            # the plant runs on again; the controller keeps the tuned settings
            saved = self._saved.get("plant", {})
            if "episode_samples" in saved:
                self._saved["plant"] = {"episode_samples": saved["episode_samples"]}
                self.restore(("plant",))
            self._saved.clear()
            self.result = result
        except Exception as err:  # noqa: BLE001 (reported, then the node ends)
            if self._stopping.is_set():
                self.result = {"error": "stopped"}
                return  # shutdown() restores
            if isinstance(err, EpisodeError):
                self.get_logger().error(f"tuning failed: {err}")
            else:
                self.get_logger().error(f"tuning failed: {err}\n{traceback.format_exc()}")
            self.result = {"error": str(err)}
            self.exit_status = 1
            self.restore()
        finally:
            if self.guard.values["exit_when_done"] and not self._stopping.is_set():
                node_main.STOP.set()

    def tune(self) -> dict:
        p = self.guard.values
        log = self.get_logger()
        sc, key = load_scenario(p["scenario"], p["candidate"])
        base = sc.candidate(key).controller
        n = int(round(p["episode_duration"] / sc.sample_time))
        self._prepare_plant(sc, n)
        settings = (sc.pso or OptimizerSettings()).replace(
            iterations=p["iterations"], particles=p["particles"], seed=p["seed"]
        )
        if p["method"]:
            settings = settings.replace(method=p["method"])
        names = settings.parameters
        log.info(
            f"scenario {sc.id}, candidate {key}: tuning {names} over "
            f"{p['episode_duration']:g} s episodes ({p['mode']})"
        )

        def config_of(position):
            return base.replace(**dict(zip(names, map(float, position), strict=True)))

        def values_of(position) -> dict:
            return controller_values(config_of(position), sc.reference)

        before_ep, before = self.episode(
            "before", controller_values(base, sc.reference), n, sc.sample_time
        )
        log.info(f"before: ITAE {before['itae']:.6g} rad*s^2")
        search = self._offline if p["mode"] == "offline" else self._online
        best_x, history = search(sc, base, settings, values_of, n)
        after_values = values_of(best_x)
        after_ep, after = self.episode("after", after_values, n, sc.sample_time)
        tuned = {k: after_values[k] for k in names}
        log.info(f"after: ITAE {after['itae']:.6g} rad*s^2 with {tuned}")
        settings_after = tuned_settings(config_of(best_x))
        return self._write(
            sc, key, before_ep, before, after_ep, after, tuned, history, settings_after
        )

    def _prepare_plant(self, sc, n: int):
        """The scenario's plant settings; ``episode_samples`` makes a lockstep plant
        hold after each episode, so nothing runs (or is recorded) between episodes."""
        plant = {
            "model_units": sc.plant.model_units,
            "friction": sc.plant.friction,
            "U0": sc.plant.U0,
            "initial_angle": sc.reference.initial,
            "episode_samples": n,
        }
        with self._changes:
            if self._stopping.is_set():
                raise EpisodeError("stopped")
            self._save("plant", plant)
            self._set_plant(plant)

    def _offline(self, sc, base, settings, values_of, n: int):
        """The optimiser on the batch simulator, then the best distinct candidates live;
        the best live one wins (the first on a tie)."""
        ref = sc.reference.series(n, sc.sample_time)
        start = {"initial_angle": sc.reference.initial, "progress": False}
        what = f"{settings.method} {settings.iterations} x {settings.particles}"
        if sc.spread is None:
            res = tuning.tune(sc.plant, base, ref, settings, **start)
        else:
            from . import distribute, robust

            plants = sc.spread.variations(sc.plant)
            with distribute.backend(self.guard.values["scheduler"] or None) as where:
                res = robust.robust_tune(
                    plants, base, ref, settings, scoring=sc.robust, backend=where, **start
                )
            what += f", {sc.robust.aggregate} of {len(plants)} plant variations"
        self.get_logger().info(
            f"offline ({what}) in {res.wall_time:.2f} s, best simulated "
            f"{'score' if sc.spread else 'ITAE'} {res.best_fitness:.6g}"
        )
        agreed = portfolio.agreement(res.info)
        if agreed:
            log = self.get_logger().warning if agreed[0] else self.get_logger().info
            log(agreed[1])
        trials = []
        for i, (x, simulated) in enumerate(distinct_best(res, self.guard.values["confirm"])):
            _, m = self.episode(f"confirm {i}", values_of(x), n, sc.sample_time)
            gains = ", ".join(f"{k}={v:.4f}" for k, v in zip(settings.parameters, x, strict=True))
            self.get_logger().info(
                f"confirm {i}: {gains}: live ITAE {m['itae']:.6g}, simulated {simulated:.6g}"
            )
            trials.append((m["itae"], i, x))
        return min(trials, key=lambda tr: (tr[0], tr[1]))[2], res.history

    def _online(self, sc, base, settings, values_of, n: int):
        """PSO with every fitness evaluation a live episode."""
        count = 0

        def live_fitness(pos):
            nonlocal count
            out = np.empty(pos.shape[0])
            for i, x in enumerate(pos):
                _, m = self.episode(f"online {count}", values_of(x), n, sc.sample_time)
                count += 1
                out[i] = m["itae"]
            return out

        res = pso.minimize(live_fitness, settings, progress=False, desc="online PSO")
        self.get_logger().info(
            f"online PSO: {count} live episodes, best ITAE {res.best_fitness:.6g}"
        )
        return res.best, res.history

    def _write(
        self, sc, key, before_ep, before, after_ep, after, tuned, history, settings_after
    ) -> dict:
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
        r = sc.reference
        comment = (
            f"scenario {sc.id}, candidate {key}: tuned {', '.join(tuned)}\n"
            f"its episodes ran reference_mode {r.mode}, reference_target {r.target!r} rad, "
            f"reference_rate {r.rate!r} rad/s (not set here: the default takes `reference`)"
        )
        (self.bag / "tuned.yaml").write_text(
            tuned_yaml(self.guard.values["controller"], settings_after, comment)
        )
        drawn = before_ep is not None and after_ep is not None
        drawn = drawn and plot_before_after(self.recorder, self.bag / "before_after.png", sc.id)
        figure = ", before_after.png" if drawn else " (no recording: no before_after.png)"
        self.get_logger().info(f"wrote {self.bag}/summary.json, tuned.yaml{figure}")
        return summary

    #: node_main.run spins the node while shutdown() runs: restoring takes service calls
    SHUTDOWN_SPINS = True

    def shutdown(self):
        self._stopping.set()
        self.client.abort()
        if self._worker.is_alive():
            self.get_logger().info("stopped mid-run: restoring the controller and the plant")
        self.restore()
        if self.recorder:
            self.recorder.close()


def distinct_best(res, k: int, rtol: float = 1e-4) -> list[tuple[np.ndarray, float]]:
    """The ``k`` best finite (position, fitness) pairs a run evaluated, best first, no
    two at the same position: one within ``rtol`` (relative, in every coordinate) of a
    pick counts as that pick. A converged swarm evaluates one point many times, and a
    valley walk points a ten-millionth of the box apart; confirming them live again
    and again says nothing new."""
    flat_f = res.fitness.reshape(-1)
    flat_x = res.positions.reshape(len(flat_f), -1)
    picks: list[tuple[np.ndarray, float]] = []
    for j in np.argsort(flat_f, kind="stable"):
        x = flat_x[j]
        if not math.isfinite(flat_f[j]):
            break  # sorted: the rest are inf too
        if all(np.any(np.abs(x - p) > rtol * np.maximum(np.abs(p), 1e-300)) for p, _ in picks):
            picks.append((x, float(flat_f[j])))
            if len(picks) == k:
                break
    return picks


def plot_before_after(recorder: Recorder | None, path: Path, title: str) -> bool:
    """The recording's "before" and "after" episodes drawn as ``theodolite-bag plot
    --overlay -e before -e after`` draws them (one plotting path: SI from the bag's
    parameters, the true disturbance from plant_truth). The run is over, so the
    recording is finished first. False, and no figure, without a recording."""
    if recorder is None:
        return False
    from theodolite_bag.bag_tool import plot_bag

    recorder.settle()  # the "after" episode's last batch of rows may be on its way
    recorder.close()
    title = f"{title}: before and after tuning"
    plot_bag(recorder.writer.path, path, overlay=True, episodes=["before", "after"], title=title)
    return True


def main(args=None) -> int:
    return node_main.run(Tuner, args, executor_factory=lambda: MultiThreadedExecutor(2))
