"""The few lines every node's ``main()`` shares: init, spin, clean shutdown.

Ctrl-C (SIGINT) and SIGTERM both end the spin; the node's ``shutdown()`` hook (if
any) runs before the node is destroyed, so a plant can apply 0 V and a recorder can
close its bag.
"""

from __future__ import annotations

import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


def run(node_factory, args=None, executor_factory=SingleThreadedExecutor) -> int:
    rclpy.init(args=args if args is not None else sys.argv)
    # SIGTERM is what process managers and tests send; treat it like Ctrl-C
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    node = None
    try:
        node = node_factory()
        executor = executor_factory()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            hook = getattr(node, "shutdown", None)
            if hook is not None:
                hook()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
