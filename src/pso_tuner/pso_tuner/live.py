"""Episodes on the live graph, seen from a client node: set the controller's gains
atomically through its parameter service, reset the plant, and collect what the loop
publishes until the episode has its samples (docs/graph.md "Episode protocol").

Used by the tuner node, the demo and the integration tests. Call the blocking methods
from a thread other than the one spinning the node's executor.
"""

from __future__ import annotations

import copy
import math
import threading
from dataclasses import dataclass

import numpy as np
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from theodolite_common import diagnostics, qos
from theodolite_common.processes import wait_until


def _deep(profile: QoSProfile, depth: int = 20_000) -> QoSProfile:
    deep = copy.copy(profile)
    deep.depth = depth
    return deep


def _key(stamp_ns: int) -> float:
    """A sample's key: its stamp in float64 seconds, formed as the controller forms the
    ``stamp`` field of controller_state (int ns * 1e-9), so the two match bit for bit."""
    return stamp_ns * 1e-9


class EpisodeError(RuntimeError):
    """An episode could not be run (service missing, refused, timed out)."""


def call(client, request, timeout: float, took_effect=None, attempts: int = 3):
    """The response of one service call; EpisodeError if the service is not there
    within ``timeout`` or does not answer within ``timeout`` more.

    A request sent just after discovery can be lost in DDS before the server's reader
    has matched: asking again is the known remedy. Its answer can be lost the same way
    (the server's writer not yet matched to this client's reader), and then asking
    again does the work twice: a request that is not idempotent (a plant reset: two
    resets make two episodes, and the client waits for the first, long gone) gives
    ``took_effect``, true once the client sees the request's effect, and is then not
    asked again: the result is None when only the effect came."""
    if not client.wait_for_service(timeout_sec=timeout):
        raise EpisodeError(f"service {client.srv_name} not available")
    per_attempt = timeout / attempts
    for _ in range(attempts):
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _, done=done: done.set())
        if took_effect is None:
            answered = done.wait(per_attempt)
        else:
            answered = wait_until(lambda d=done: d.is_set() or took_effect(), per_attempt)
        if done.is_set():
            return future.result()
        client.remove_pending_request(future)
        if answered:
            return None  # the effect is there, its answer is not
    raise EpisodeError(f"service {client.srv_name} did not answer in {timeout:g} s")


def parameter(name: str, value) -> ParameterMsg:
    """An rcl_interfaces Parameter message for a Python value."""
    return Parameter(name, value=value).to_parameter_msg()


def value_of(value: ParameterValue):
    """The Python value of an rcl_interfaces ParameterValue (None if not set)."""
    return Parameter.from_parameter_msg(ParameterMsg(name="_", value=value)).value


@dataclass
class Episode:
    """One episode as the graph published it, SI, sample-aligned by encoder stamp."""

    episode: int
    stamp: np.ndarray  # s, encoder sample time
    y: np.ndarray  # rad, encoder angle
    omega: np.ndarray  # rad/s, encoder velocity
    state: dict[str, np.ndarray]  # controller_state fields, per sample

    @property
    def t(self) -> np.ndarray:
        """Episode time of each sample (s)."""
        return self.stamp - self.stamp[0]


class _Collector:
    def __init__(self):
        self.lock = threading.Lock()
        self.reset(-1, 0)

    def reset(self, episode: int, n: int, min_pairs: int | None = None, end: float = math.inf):
        self.episode, self.n = episode, n
        self.encoder: dict[int, tuple[float, float]] = {}
        self.state: dict[int, tuple[float, ...]] = {}
        self.pairs = 0  # samples with both their encoder message and controller state
        # with samples missing, the episode is over once a sample at or past its last
        # sample time ``end`` (episode time, s) has come and ``min_pairs`` are complete
        self.min_pairs = n if min_pairs is None else min_pairs
        self.end = end
        self.past_end = False
        self.done = threading.Event()

    def check_done(self):
        if self.pairs >= self.n or (self.past_end and self.pairs >= self.min_pairs):
            self.done.set()


class EpisodeClient:
    """Drives episodes of the controller named ``controller`` on plant ``plant``."""

    def __init__(
        self,
        node: Node,
        controller: str = "controller",
        plant: str = "plant",
        timeout: float = 10.0,
    ):
        self.node = node
        self.timeout = timeout
        self._set = {
            name: node.create_client(
                SetParametersAtomically, f"{node_name}/set_parameters_atomically"
            )
            for name, node_name in (("controller", controller), ("plant", plant))
        }
        self._reset = node.create_client(Trigger, f"{plant}/reset")
        self._get = {
            "controller": node.create_client(GetParameters, f"{controller}/get_parameters"),
            "plant": node.create_client(GetParameters, f"{plant}/get_parameters"),
        }
        self._c = _Collector()
        self.state_fields: tuple[str, ...] = ()
        self._i_t = 0  # of "t" in state_fields
        self.last_episode = -1
        self.bad_frame_ids = 0  # encoder messages whose episode number was no number
        self._aborted = threading.Event()
        # A Python client can fall seconds behind two 1 kHz streams on a busy machine; a
        # deep reader history lets it catch up instead of losing the episode's start.
        node.create_subscription(JointState, "encoder", self._on_encoder, _deep(qos.LOOP))
        node.create_subscription(
            Float64MultiArray, "controller_state", self._on_state, _deep(qos.DIAGNOSTIC)
        )

    # --- callbacks (executor thread) ---------------------------------------------
    def _on_encoder(self, msg: JointState):
        try:
            ep = int(msg.header.frame_id or -1)
        except ValueError:
            # not the plant's episode number (another publisher on the topic): not a
            # sample of any episode; an exception here would end the node's spin
            self.bad_frame_ids += 1
            if self.bad_frame_ids == 1 or self.bad_frame_ids % 1000 == 0:
                self.node.get_logger().warning(
                    f"ignored an encoder message with frame_id {msg.header.frame_id!r}, "
                    f"not an episode number ({self.bad_frame_ids} so far)"
                )
            return
        self.last_episode = ep
        c = self._c
        if ep != c.episode:
            return
        key = _key(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        with c.lock:
            if len(c.encoder) < c.n and key not in c.encoder:
                c.encoder[key] = (msg.position[0], msg.velocity[0])
                state = c.state.get(key)
                if state is not None:
                    self._matched(True, state[self._i_t])

    def _on_state(self, msg: Float64MultiArray):
        fields, table = diagnostics.rows(msg)
        if "stamp" not in fields:
            return  # not a controller_state this client can match to samples
        if not self.state_fields:
            self.state_fields = fields
            self._i_t = fields.index("t")
        c = self._c
        if c.episode < 0 or fields != self.state_fields:
            return
        i_stamp, i_t = fields.index("stamp"), self._i_t
        with c.lock:
            # the two topics arrive in either order: keep states until their sample shows
            for row in table.tolist():
                key = row[i_stamp]
                if key not in c.state:
                    c.state[key] = tuple(row)
                    self._matched(key in c.encoder, row[i_t])

    def _matched(self, pair: bool, t: float):
        """A sample's encoder message or state came; ``pair``: now both have. Only a
        pair belongs to this episode for sure (late rows of the last one have no
        encoder sample in it), so only a pair can mark the episode's end."""
        c = self._c
        if pair:
            c.pairs += 1
            c.past_end |= t >= c.end
            c.check_done()

    # --- blocking calls (worker thread) ------------------------------------------
    def abort(self):
        """Make the blocking calls in progress, and every later one, raise EpisodeError
        at once (the node is stopping)."""
        self._aborted.set()
        self._c.done.set()

    def _check_aborted(self):
        if self._aborted.is_set():
            raise EpisodeError("stopped")

    def wait_ready(self, timeout: float | None = None):
        """Block until plant and controller are both spinning (their topics flow)."""
        timeout = self.timeout if timeout is None else timeout
        ready = wait_until(
            lambda: self._aborted.is_set() or (self.last_episode >= 0 and self.state_fields),
            timeout,
        )
        self._check_aborted()
        if not ready:
            raise EpisodeError(
                "no encoder sample from the plant or no controller_state "
                f"from the controller within {timeout:g} s"
            )

    def _call(self, client, request, timeout: float | None = None, took_effect=None):
        return call(client, request, self.timeout if timeout is None else timeout, took_effect)

    def get_values(self, which: str, names, timeout: float | None = None) -> dict:
        """Current values of parameters ``names`` of the ``controller`` or ``plant``."""
        names = list(names)
        res = self._call(self._get[which], GetParameters.Request(names=names), timeout=timeout)
        return {n: value_of(v) for n, v in zip(names, res.values, strict=True)}

    def set_values(self, which: str, values: dict, timeout: float | None = None):
        """Set ``values`` on the ``controller`` or ``plant`` as one atomic set;
        (accepted, reason). Works after abort() too: restoring on the way out uses it."""
        req = SetParametersAtomically.Request(
            parameters=[parameter(k, v) for k, v in values.items()]
        )
        result = self._call(self._set[which], req, timeout=timeout).result
        return result.successful, result.reason

    def set_gains(self, values: dict) -> tuple[bool, str]:
        """Set ``values`` on the controller as one atomic set; (accepted, reason)."""
        self._check_aborted()
        self.wait_ready()
        return self.set_values("controller", values)

    def run(
        self,
        n_samples: int,
        timeout: float | None = None,
        min_fraction: float = 1.0,
        sample_time: float | None = None,
    ) -> Episode:
        """Reset the plant and collect the first ``n_samples`` of the new episode.

        In lockstep every sample arrives. On the wall clock a loaded machine can make
        the plant skip a sample or the controller sit one out (stale feedback); with
        ``min_fraction`` < 1 the episode is returned if at least that share of its
        samples came: as soon as one at or past its last sample time has come (given
        ``sample_time``), else at the timeout. ``state["t"]`` tells each one's episode
        time; samples past the episode's end are left out.
        """
        c = self._c
        self.wait_ready()
        end = math.inf if sample_time is None else (n_samples - 1.5) * sample_time
        with c.lock:
            # the plant numbers its episodes; a reset starts number last + 1
            c.reset(self.last_episode + 1, n_samples, math.ceil(min_fraction * n_samples), end)
            if self._aborted.is_set():
                c.done.set()
        expected = c.episode
        res = self._call(
            self._reset, Trigger.Request(), took_effect=lambda: self.last_episode >= expected
        )
        if res is not None and not res.success:
            raise EpisodeError(f"plant reset refused: {res.message}")
        done = c.done.wait(timeout if timeout is not None else self.timeout + n_samples * 0.01)
        self._check_aborted()
        if not done and c.pairs < min_fraction * n_samples:
            episode, c.episode = c.episode, -1
            elsewhere = (
                f" (the plant's samples are of episode {self.last_episode})"
                if self.last_episode != episode
                else ""
            )
            raise EpisodeError(
                f"episode {episode}: {c.pairs} of {n_samples} samples arrived in time{elsewhere}"
            )
        with c.lock:
            episode = c.episode
            c.episode = -1  # collect nothing until the next run
            i_t = self._i_t
            last = end + sample_time if sample_time is not None else math.inf
            stamps = sorted(s for s in c.encoder if s in c.state and c.state[s][i_t] <= last)
            stamps = stamps[:n_samples]
            enc = np.array([c.encoder[s] for s in stamps])
            st = np.array([c.state[s] for s in stamps])
        return Episode(
            episode=episode,
            stamp=np.array(stamps),
            y=enc[:, 0],
            omega=enc[:, 1],
            state={name: st[:, i] for i, name in enumerate(self.state_fields)},
        )
