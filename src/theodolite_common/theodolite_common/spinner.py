"""A background thread that spins an executor until told to stop.

rclpy's ``spin()`` in a thread, shut down from outside, can die inside the callback
in progress (rclpy 7.1: shutdown does not wait for it); spinning once at a time until
an event is set ends between callbacks instead. Ctrl-C shuts the context down under
the thread, and rclpy then raises one of several kinds: that ends the thread quietly,
anything else while the context is alive is re-raised.
"""

from __future__ import annotations

import threading


class Spinner:
    """``with Spinner(executor, node):`` spins ``executor`` in a daemon thread for the
    block's duration (or between :meth:`start` and :meth:`stop`)."""

    def __init__(self, executor, node, period: float = 0.02):
        self.executor, self.node, self.period = executor, node, period
        self._halt = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._halt.is_set():
            try:
                self.executor.spin_once(timeout_sec=self.period)
            except Exception:
                if self.node.context.ok():
                    raise
                return

    def start(self) -> Spinner:
        self._thread.start()
        return self

    def stop(self, timeout: float = 10.0) -> None:
        self._halt.set()
        if self._thread.is_alive():
            self._thread.join(timeout)

    def __enter__(self) -> Spinner:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
