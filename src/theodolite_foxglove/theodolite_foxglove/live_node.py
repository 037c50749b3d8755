"""``theodolite-live``: the running servo loop in the Foxglove app, live.

A ROS node that serves the graph's topics over Foxglove's WebSocket protocol
(``foxglove.websocket.v1``, served by ``foxglove-sdk``), as foxglove_bridge does for a
full ROS install: each topic is a channel with its ROS 2 schema (``ros2msg``) and its
messages as the CDR bytes that came off the wire, so Foxglove's ROS panels decode
them as they do from foxglove_bridge. Open ``ws://127.0.0.1:8765`` in the app (Open
connection, Foxglove WebSocket) and load a layout from ``docs/foxglove/``.

Watching must never disturb the 1 kHz loop, so:

- a topic is subscribed only while a client watches it, with best-effort, depth-1
  readers: the loop's publishers never wait for the viewer, and a reader holds the
  newest message only;
- one timer at ``max_rate`` (default 50 Hz), running only while a client watches,
  takes the newest message of each watched topic and sends it on: at most
  ``max_rate`` messages a second per topic (batched diagnostics carry 10 samples a
  message, so they arrive whole up to 10x that rate in samples);
- the viewer is its own process: its Python and the SDK's WebSocket threads never
  share a GIL with the plant or the controller.

The controller's parameters are the app's parameters (``/controller.beta1``); a set
goes through the controller's own set_parameters service, so it is validated exactly
as ``ros2 param set`` is, and a refusal comes back as a status message with the
controller's reason. The plant's and controller's ``~/reset`` services are the app's
services (std_srvs/Trigger).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import foxglove
from foxglove import Capability, Channel, MessageSchema, Schema, Service, ServiceSchema
from foxglove.websocket import ServerListener, StatusLevel
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_srvs.srv import Trigger

from theodolite_bag.recorder import message_class
from theodolite_bag.schemas import schema_for
from theodolite_common import qos
from theodolite_common.intake import Intake
from theodolite_common.node_main import EventsLoop, run
from theodolite_common.ros_params import ParameterGuard
from theodolite_common.schema import ParamSpec
from theodolite_common.schema import Schema as ParamSchema

SCHEMA = ParamSchema(
    [
        ParamSpec(
            "address",
            "127.0.0.1",
            "interface the WebSocket server listens on; 127.0.0.1 keeps it to this "
            "machine, 0.0.0.0 opens it to the network",
            read_only=True,
        ),
        ParamSpec(
            "port", 8765, "WebSocket port (0: a free one, logged)", lo=0, hi=65535, integer=True,
            read_only=True,
        ),
        ParamSpec(
            "max_rate",
            50.0,
            "most messages per second sent on per topic; the newest message wins (a "
            "plot needs no more; each message costs the 2-core machine the loop runs on)",
            "Hz",
            lo=1.0,
            hi=1000.0,
        ),
        ParamSpec(
            "topics",
            "encoder,motor_voltage,reference,controller_state,plant_truth,tuner/episode",
            "topics served, comma-separated (relative names resolve in the node's "
            "namespace and follow remapping); each once a publisher gives its type",
            read_only=True,
        ),
        ParamSpec(
            "controller",
            "controller",
            "node whose parameters the app gets and sets (empty: none)",
            read_only=True,
        ),
        ParamSpec(
            "services",
            "plant/reset,controller/reset",
            "std_srvs/Trigger services the app may call, comma-separated (empty: none)",
            read_only=True,
        ),
    ]
)  # fmt: skip
CALL_TIMEOUT = 2.0  # s: a parameter or service call the app waits for
DISCOVERY_PERIOD = 1.0  # s between looks at the graph for the topics' types
SEPARATOR = "."  # "/controller.beta1", as foxglove_bridge names node parameters


def split_names(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


@dataclass
class Served:
    """One topic served: its channel, and its reader while a client watches it."""

    topic: str
    type_name: str
    channel: Channel
    latched: bool
    intake: Intake | None = None


class _Listener(ServerListener):
    """The SDK calls these from its own threads; each hands over to the node."""

    def __init__(self, node: LiveNode):
        self.node = node

    def on_subscribe(self, client, channel):
        self.node.watch(channel.topic, True)

    def on_unsubscribe(self, client, channel):
        self.node.watch(channel.topic, False)

    def on_get_parameters(self, client, param_names, request_id=None):
        return self._logged(self.node.get_remote_parameters, param_names)

    def on_set_parameters(self, client, parameters, request_id=None):
        return self._logged(self.node.set_remote_parameters, parameters)

    def _logged(self, call, arg):
        # the SDK drops what a callback raises; a failure must at least be seen
        try:
            return call(arg)
        except Exception as err:  # noqa: BLE001
            self.node.get_logger().error(f"{call.__name__} failed: {type(err).__name__}: {err}")
            return []


class LiveNode(Node):
    def __init__(self):
        super().__init__("live")
        self._guard = ParameterGuard(self, SCHEMA, dict, self._on_parameters)
        v = self._guard.values
        self._served: dict[str, Served] = {}
        self._watched: set[str] = set()
        self._lock = threading.Lock()
        self._wanted = {self.resolve_topic_name(t): t for t in split_names(v["topics"])}
        self._params = None
        self._controller = ""
        if v["controller"]:
            self._params = AsyncParameterClient(self, v["controller"])
            # the node's resolved name, as the app shows it: "/controller"
            probe = self.resolve_service_name(f"{v['controller']}/get_parameters")
            self._controller = probe.rsplit("/", 1)[0]
        services = [self._service(name) for name in split_names(v["services"])]
        capabilities = [Capability.Parameters] if self._params else []
        capabilities += [Capability.Services] if services else []
        self._server = foxglove.start_server(
            name=f"theodolite {self.get_fully_qualified_name()}",
            host=v["address"],
            port=v["port"],
            capabilities=capabilities,
            server_listener=_Listener(self),
            supported_encodings=["cdr"],
            services=services or None,
        )
        self._tick = self.create_timer(1.0 / v["max_rate"], self._forward)
        self._tick.cancel()
        self.create_timer(DISCOVERY_PERIOD, self._discover)
        self.get_logger().info(
            f"Foxglove WebSocket on ws://{v['address']}:{self._server.port} serving "
            f"{', '.join(self._wanted)} at most {v['max_rate']:g} Hz each"
        )

    @property
    def port(self) -> int:
        return self._server.port

    def _on_parameters(self, _built, changes):
        if "max_rate" in changes:
            self.destroy_timer(self._tick)
            self._tick = self.create_timer(1.0 / changes["max_rate"], self._forward)
            self._tick.cancel()  # the next look at the graph starts it if someone watches

    # -- topics --------------------------------------------------------------------

    def _discover(self):
        # the forwarding timer runs only while someone watches: idle, the node costs
        # next to nothing (measured: 5 % of a core for a bare 200 Hz timer)
        with self._lock:
            watching = bool(self._watched) or any(s.intake for s in self._served.values())
        if watching and self._tick.is_canceled():
            self._tick.reset()
        elif not watching and not self._tick.is_canceled():
            self._tick.cancel()
        for topic, types in self.get_topic_names_and_types():
            if topic not in self._wanted or topic in self._served:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # a type from a subscriber only: wait for a publisher
            type_name = types[0]
            schema = schema_for(type_name)
            latched = any(
                i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos
            )
            channel = Channel(
                topic,
                message_encoding="cdr",
                schema=Schema(name=type_name, encoding=schema.encoding, data=schema.text.encode()),
            )
            with self._lock:
                self._served[topic] = Served(topic, type_name, channel, latched)

    def watch(self, topic: str, on: bool) -> None:
        """A client (un)subscribed ``topic``; the timer opens or closes its reader."""
        with self._lock:
            (self._watched.add if on else self._watched.discard)(topic)

    def _forward(self):
        now = self.get_clock().now().nanoseconds
        with self._lock:
            served = list(self._served.values())
            watched = set(self._watched)
        for s in served:
            if s.topic in watched and s.intake is None:
                profile = qos.LATCHED if s.latched else qos.VIEWER
                s.intake = Intake(self, message_class(s.type_name), s.topic, profile, raw=True)
            elif s.topic not in watched and s.intake is not None:
                s.intake.destroy()
                s.intake = None
            if s.intake is None:
                continue
            taken = list(s.intake.take(16))
            if taken:
                s.channel.log(bytes(taken[-1][0]), log_time=now)

    # -- parameters ----------------------------------------------------------------

    def _wait(self, future):
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(CALL_TIMEOUT):
            raise TimeoutError(f"no answer from {self._controller} in {CALL_TIMEOUT:g} s")
        return future.result()

    def _own_names(self, names) -> list[str]:
        prefix = self._controller + SEPARATOR
        return [n[len(prefix) :] for n in names if n.startswith(prefix)]

    def get_remote_parameters(self, names) -> list:
        """The controller's parameters (all of them when ``names`` is empty)."""
        try:
            wanted = self._own_names(names)
            if not names:
                wanted = list(self._wait(self._params.list_parameters()).result.names)
            values = self._wait(self._params.get_parameters(wanted)).values
        except TimeoutError as err:
            self._server.publish_status(str(err), StatusLevel.Warning)
            return []
        return [
            foxglove.Parameter(
                self._controller + SEPARATOR + name,
                value=parameter_value_to_python(value),
                **({"type": foxglove.ParameterType.Float64} if value.type == 3 else {}),
            )
            for name, value in zip(wanted, values, strict=True)
            if value.type != ParameterType.PARAMETER_NOT_SET
        ]

    def set_remote_parameters(self, parameters) -> list:
        """Set each through the controller's own validation; answer what it now holds."""
        names = self._own_names([p.name for p in parameters])
        try:
            current = self._wait(self._params.get_parameters(names)).values
            wanted = []
            for name, p, old in zip(names, parameters, current, strict=True):
                value = p.get_value()
                if old.type == ParameterType.PARAMETER_DOUBLE and isinstance(value, int):
                    value = float(value)  # JSON carries 50.0 as 50
                wanted.append(Parameter(name, value=value))
            results = self._wait(self._params.set_parameters(wanted)).results
        except (TimeoutError, TypeError, ValueError) as err:
            self._server.publish_status(f"parameters not set: {err}", StatusLevel.Warning)
            return self.get_remote_parameters([p.name for p in parameters])
        for param, result in zip(wanted, results, strict=True):
            if not result.successful:
                self._server.publish_status(
                    f"{self._controller}{SEPARATOR}{param.name} refused: {result.reason}",
                    StatusLevel.Warning,
                )
        return self.get_remote_parameters([p.name for p in parameters])

    # -- services ------------------------------------------------------------------

    def _service(self, name: str) -> Service:
        client = self.create_client(Trigger, name)
        resolved = self.resolve_service_name(name)

        def handler(request) -> bytes:
            if not client.service_is_ready():
                raise RuntimeError(f"{resolved} is not available")
            deserialize_message(request.payload, Trigger.Request)
            future = client.call_async(Trigger.Request())
            return serialize_message(self._wait(future))

        return Service(
            resolved,
            schema=ServiceSchema(
                "std_srvs/srv/Trigger",
                request=_cdr("std_srvs/srv/Trigger_Request", ""),
                response=_cdr("std_srvs/srv/Trigger_Response", "bool success\nstring message\n"),
            ),
            handler=handler,
        )

    def destroy_node(self):
        self._server.stop()
        with self._lock:
            for s in self._served.values():
                if s.intake is not None:
                    s.intake.destroy()
                s.channel.close()
        return super().destroy_node()


def _cdr(name: str, text: str) -> MessageSchema:
    return MessageSchema(
        encoding="cdr", schema=Schema(name=name, encoding="ros2msg", data=text.encode())
    )


def main(args=None) -> int:
    return run(LiveNode, args, executor_factory=EventsLoop)
