"""Give one test run (or one demo) a ROS domain of its own on this machine.

Two runs on one machine must never see each other's nodes: each takes a domain id
that no other live run holds (an flock'ed file per id, released when the process
exits, even on SIGKILL) and limits discovery to localhost.
"""

from __future__ import annotations

import fcntl
import os
import random
import tempfile

#: Fast DDS maps domain ids above ~101 to invalid ports on Linux; 0 is everyone's default.
DOMAIN_IDS = range(1, 101)

_held = []  # keep the lock files open for the life of the process


def claim_domain(env=os.environ) -> int:
    """Pick a free ROS_DOMAIN_ID, lock it for this process, and set up ``env``."""
    ids = list(DOMAIN_IDS)
    random.Random(os.getpid()).shuffle(ids)
    for domain in ids:
        path = os.path.join(tempfile.gettempdir(), f"theodolite-ros-domain-{domain}.lock")
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        _held.append(fd)
        env["ROS_DOMAIN_ID"] = str(domain)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env.pop("ROS_STATIC_PEERS", None)
        env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
        return domain
    raise RuntimeError("no free ROS domain id in 1..100 on this machine")
