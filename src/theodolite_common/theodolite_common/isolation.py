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

_held: dict[int, int] = {}  # domain -> its lock file, open while this process holds it
_used: list[int] = []  # domains this process has claimed, least recently first


def claim_domain(env=os.environ) -> int:
    """Pick a free ROS_DOMAIN_ID, lock it for this process, and set up ``env``.

    A domain this process has claimed before comes last, least recently used first:
    the participants of what ran in it (a SIGKILLed node within its DDS lease) may
    still be in its graph."""
    ids = list(DOMAIN_IDS)
    random.Random(os.getpid()).shuffle(ids)
    order = [d for d in ids if d not in _used] + [d for d in _used if d in ids]
    for domain in order:
        path = os.path.join(tempfile.gettempdir(), f"theodolite-ros-domain-{domain}.lock")
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        _held[domain] = fd
        if domain in _used:
            _used.remove(domain)
        _used.append(domain)
        env["ROS_DOMAIN_ID"] = str(domain)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env.pop("ROS_STATIC_PEERS", None)
        env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
        return domain
    raise RuntimeError("no free ROS domain id in 1..100 on this machine")


def release_domain(domain: int) -> None:
    """Give back a domain this process claimed (its lock), for other runs to take."""
    fd = _held.pop(domain, None)
    if fd is not None:
        os.close(fd)
