"""A minimal client of Foxglove's WebSocket protocol (``foxglove.websocket.v1``, served
by foxglove-sdk under its newer name ``foxglove.sdk.v1``), written
from the protocol's specification rather than with the SDK that serves it, so that a
test of the server is not the server checking itself. It does what the app does
first: read the server's channels, subscribe some, receive their messages, get and
set parameters, call a service. ``benchmarks/loop_health.py --viewer`` uses it as
the watching app.
"""

from __future__ import annotations

import json
import struct
import time
from dataclasses import dataclass, field

from websockets.sync.client import connect

#: the protocol's current name (foxglove-sdk, foxglove_bridge >= 3) and its first; the
#: messages are the same (github.com/orgs/foxglove/discussions/1131)
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
OP_MESSAGE_DATA = 0x01
OP_SERVICE_REQUEST = 0x02
OP_SERVICE_RESPONSE = 0x03


@dataclass
class Received:
    topic: str
    log_time_ns: int
    payload: bytes


@dataclass
class ProbeClient:
    """Connects to ``url``; :meth:`pump` reads what arrives, in the calling thread."""

    url: str
    channels: dict[str, dict] = field(default_factory=dict)  # topic -> advertised channel
    services: dict[str, dict] = field(default_factory=dict)  # name -> advertised service
    messages: list[Received] = field(default_factory=list)
    statuses: list[dict] = field(default_factory=list)
    replies: dict[str, dict] = field(default_factory=dict)  # request id -> reply
    service_replies: dict[int, bytes] = field(default_factory=dict)  # call id -> payload
    server_info: dict = field(default_factory=dict)
    keep_payloads: bool = True
    counts: dict[str, int] = field(default_factory=dict)

    def __post_init__(self):
        self._connection = connect(self.url, subprotocols=SUBPROTOCOLS, max_size=None)
        self._ws = self._connection.__enter__()
        self._subs: dict[int, str] = {}  # subscription id -> topic
        self._next = 1

    def close(self):
        self._connection.__exit__(None, None, None)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def pump(self, seconds: float) -> None:
        """Handle every frame that arrives within ``seconds``."""
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            try:
                frame = self._ws.recv(timeout=left)
            except TimeoutError:
                return
            if isinstance(frame, bytes):
                self._binary(frame)
            else:
                self._text(json.loads(frame))

    def pump_until(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            self.pump(min(0.1, deadline - time.monotonic()))
        return bool(predicate())

    def _text(self, msg: dict) -> None:
        op = msg.get("op")
        if op == "serverInfo":
            self.server_info = msg
        elif op == "advertise":
            for ch in msg["channels"]:
                self.channels[ch["topic"]] = ch
        elif op == "unadvertise":
            gone = set(msg["channelIds"])
            self.channels = {t: c for t, c in self.channels.items() if c["id"] not in gone}
        elif op == "advertiseServices":
            for srv in msg["services"]:
                self.services[srv["name"]] = srv
        elif op == "status":
            self.statuses.append(msg)
        elif op == "parameterValues" and msg.get("id"):
            self.replies[msg["id"]] = msg

    def _binary(self, frame: bytes) -> None:
        op = frame[0]
        if op == OP_MESSAGE_DATA:
            sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
            topic = self._subs.get(sub_id)
            if topic is None:
                return
            self.counts[topic] = self.counts.get(topic, 0) + 1
            if self.keep_payloads:
                self.messages.append(Received(topic, log_time, frame[13:]))
        elif op == OP_SERVICE_RESPONSE:
            _service_id, call_id, n = struct.unpack_from("<III", frame, 1)
            self.service_replies[call_id] = frame[13 + n :]

    def _send(self, msg: dict) -> None:
        self._ws.send(json.dumps(msg))

    def subscribe(self, *topics: str) -> None:
        subs = []
        for topic in topics:
            sub_id, self._next = self._next, self._next + 1
            self._subs[sub_id] = topic
            subs.append({"id": sub_id, "channelId": self.channels[topic]["id"]})
        self._send({"op": "subscribe", "subscriptions": subs})

    def unsubscribe_all(self) -> None:
        self._send({"op": "unsubscribe", "subscriptionIds": list(self._subs)})
        self._subs.clear()

    def _request(self, msg: dict, timeout: float) -> dict:
        req_id = f"r{self._next}"
        self._next += 1
        self._send({**msg, "id": req_id})
        if not self.pump_until(lambda: req_id in self.replies, timeout):
            raise TimeoutError(f"no reply to {msg['op']} within {timeout} s")
        return self.replies.pop(req_id)

    def get_parameters(self, names: list[str], timeout: float = 10.0) -> dict:
        reply = self._request({"op": "getParameters", "parameterNames": names}, timeout)
        return {p["name"]: p.get("value") for p in reply["parameters"]}

    def set_parameters(self, values: dict, timeout: float = 10.0) -> dict:
        params = [{"name": k, "value": v} for k, v in values.items()]
        reply = self._request({"op": "setParameters", "parameters": params}, timeout)
        return {p["name"]: p.get("value") for p in reply["parameters"]}

    def call_service(self, name: str, payload: bytes, timeout: float = 10.0) -> bytes:
        service_id = self.services[name]["id"]
        call_id, self._next = self._next, self._next + 1
        enc = b"cdr"
        frame = struct.pack("<BIII", OP_SERVICE_REQUEST, service_id, call_id, len(enc))
        self._ws.send(frame + enc + payload)
        if not self.pump_until(lambda: call_id in self.service_replies, timeout):
            raise TimeoutError(f"no reply from service {name} within {timeout} s")
        return self.service_replies.pop(call_id)


def main(argv=None) -> int:
    """``python -m theodolite_foxglove.probe URL --seconds S``: watch every channel as
    the app would for S seconds, then print the message count per topic (JSON)."""
    import argparse
    import signal
    import sys

    ap = argparse.ArgumentParser(prog="theodolite_foxglove.probe", description=main.__doc__)
    ap.add_argument("url")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--channels", type=int, default=1, help="wait for this many channels")
    args = ap.parse_args(argv)
    with ProbeClient(args.url, keep_payloads=False) as app:
        if not app.pump_until(lambda: len(app.channels) >= args.channels, 30.0):
            print(f"probe: {args.url} advertised {sorted(app.channels)}", file=sys.stderr)
            return 1
        app.pump(1.5)  # channels come as the server discovers their publishers
        app.subscribe(*app.channels)
        stop = []  # a signal only sets this: the counts so far are the answer
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.append(True))
        deadline = time.monotonic() + args.seconds
        while not stop and time.monotonic() < deadline:
            app.pump(min(0.2, deadline - time.monotonic()))
        print(json.dumps(app.counts), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
