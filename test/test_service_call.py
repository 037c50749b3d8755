"""A plant reset is asked once, even when its answer is late (pso_tuner.live.call).

The episode client asks a service again when no answer comes in time: the remedy for
a request lost in DDS just after discovery. An answer can be lost or late as well,
and a reset asked twice makes two episodes: under load, the lockstep equivalence test
then waited 100 s for an episode the second reset had already ended ("0 of 2000
samples arrived in time"). A real service that answers its first request late, over
DDS: an idempotent request is asked again, a reset that shows its effect is not.
"""

from __future__ import annotations

import threading
import time

import rosutil
from std_srvs.srv import Trigger

from pso_tuner.live import call
from theodolite_common.processes import wait_until

LATE = 1.5  # s: the first answer's delay, past the first attempt (timeout / 3)
TIMEOUT = 3.0


class _SlowReset(rosutil.Probe):
    """``~/reset`` that takes effect at once and answers its first request late."""

    def __init__(self, ctx):
        super().__init__("plant", ctx)
        self.calls = 0
        self.answered = threading.Event()
        self.create_service(Trigger, "~/reset", self._on_reset)

    def _on_reset(self, _request, response):
        self.calls += 1
        if self.calls == 1:
            time.sleep(LATE)
        response.success = True
        response.message = f"episode {self.calls}"
        self.answered.set()
        return response


def _run(took_effect_of):
    with rosutil.ros_context() as ctx:
        server = _SlowReset(ctx)
        client_node = rosutil.Probe("client", ctx)
        client = client_node.create_client(Trigger, "plant/reset")
        # apart: the server's late answer must not hold the client's executor
        with rosutil.Spinner(rosutil.executor(ctx, server)):
            with rosutil.Spinner(rosutil.executor(ctx, client_node)):
                took_effect = took_effect_of(server)
                res = call(client, Trigger.Request(), TIMEOUT, took_effect)
                assert server.answered.wait(2 * TIMEOUT)
                # a retry would be sent at TIMEOUT / 3: wait past every attempt's window
                wait_until(lambda: server.calls > 1, TIMEOUT)
                return res, server.calls


def test_an_idempotent_request_without_an_answer_is_asked_again():
    res, calls = _run(lambda server: None)
    assert calls == 2
    assert res is not None and res.success


def test_a_reset_whose_effect_shows_is_not_asked_again():
    res, calls = _run(lambda server: lambda: server.calls >= 1)
    assert calls == 1
    assert res is None or res.message == "episode 1"
