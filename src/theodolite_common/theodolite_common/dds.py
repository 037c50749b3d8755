"""The DDS settings the nodes start with: ``fastdds_loop.xml`` beside this module.

rclpy sets no reliability timing, so Fast DDS (the default rmw, and the only one on
these machines) runs every writer on its 3 s default heartbeat. At 1 kHz that frees a
writer's whole history at once, every 3 s for each reader, and the publish that comes
next waits for it: the plant's encoder went out 1.6-2 ms late, and the controller's
command up to 5 ms late, at fixed phases every 3 s (BENCHMARKS.md, "Heartbeats"). The
profile shortens the heartbeat period to 50 ms, and holds each reader's NACK
suppression for 10 ms, where Fast DDS's 0 woke its event thread for every sample and
every reader (BENCHMARKS.md, "NACK suppression").

Fast DDS reads the file named by ``FASTRTPS_DEFAULT_PROFILES_FILE`` when the process
creates its first participant, so :func:`use_loop_profile` must run before
``rclpy.init`` (``node_main.run`` calls it). A profile of the user's own, or another
rmw, is left alone.
"""

from __future__ import annotations

import os
from pathlib import Path

PROFILE = Path(__file__).with_name("fastdds_loop.xml")
#: Fast DDS 2.x reads the first, 3.x the second
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
FASTDDS_RMWS = ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")


def use_loop_profile(env=os.environ) -> str | None:
    """Point ``env`` at :data:`PROFILE` unless it names a profile of its own or another
    rmw; return the variable set, or None when ``env`` was left as it was."""
    if env.get("RMW_IMPLEMENTATION", "") not in FASTDDS_RMWS:
        return None
    if any(env.get(name) for name in PROFILE_VARS):
        return None
    env[PROFILE_VARS[0]] = str(PROFILE)
    return PROFILE_VARS[0]
