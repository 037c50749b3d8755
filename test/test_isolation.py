"""Two runs started at the same time on one machine do not see each other.

Each "run" is a child process that calls ``theodolite_common.isolation.claim_domain``
(as the root conftest.py does for every pytest run, and test/conftest.py for every
test), then starts a node that publishes its name on ``iso_chatter`` and listens
there, and reports after a few seconds which nodes it saw and whom it heard. The
children claim at the same instant (a file barrier) and in the same order of domain
ids (their shuffle is patched to one seed), so they contend for the same id and only
the lock keeps them apart.

The control: two children put in one domain (this test's own, held by this process)
see and hear each other, so the probe would notice if isolation failed.
"""

from __future__ import annotations

import json
import os
import random
import signal
import sys
from pathlib import Path

import procutil
import pytest

from theodolite_common.isolation import DOMAIN_IDS

CHILD = r"""
import json, os, random, sys, time
from pathlib import Path

tag, mode, barrier = sys.argv[1], sys.argv[2], Path(sys.argv[3])
(barrier / f"ready_{tag}").touch()
while not (barrier / "go").exists():
    time.sleep(0.001)
if mode in ("claim", "hold"):
    _Random = random.Random
    random.Random = lambda seed=None: _Random(12345)  # every child: the same order
    from theodolite_common.isolation import claim_domain
    domain = claim_domain()
else:  # the control: the domain it is given, held by the parent test
    domain = int(os.environ["ROS_DOMAIN_ID"])
if mode == "hold":
    print(json.dumps({"tag": tag, "domain": domain}), flush=True)
    while not (barrier / "done").exists():
        time.sleep(0.01)
    sys.exit(0)

import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String

rclpy.init()
node = rclpy.create_node(f"iso_{tag}")
heard = set()
node.create_subscription(String, "iso_chatter", lambda m: heard.add(m.data), 10)
pub = node.create_publisher(String, "iso_chatter", 10)
ex = SingleThreadedExecutor()
ex.add_node(node)
seen = set()
end = time.monotonic() + float(sys.argv[4])
while time.monotonic() < end:
    pub.publish(String(data=tag))
    ex.spin_once(timeout_sec=0.05)
    seen |= {n for n, _ in node.get_node_names_and_namespaces()}
print(json.dumps({
    "tag": tag, "domain": domain, "nodes": sorted(seen), "heard": sorted(heard),
    "range": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"),
}), flush=True)
node.destroy_node()
rclpy.shutdown()
"""

SPIN = 6.0  # s each node spins: ample for localhost discovery on a loaded machine


def _report(proc) -> dict:
    lines = [ln for ln in procutil.output(proc).splitlines() if ln.startswith("{")]
    assert lines, procutil.output(proc)
    return json.loads(lines[-1])


def _run_children(processes, tmp_path: Path, specs, spin: float = SPIN):
    """Start one child per (tag, mode), release them together, return their reports."""
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    barrier = tmp_path / "barrier"
    barrier.mkdir()
    procs = [
        processes.start([sys.executable, str(script), tag, mode, str(barrier), str(spin)])
        for tag, mode in specs
    ]
    assert procutil.wait_until(
        lambda: all((barrier / f"ready_{tag}").exists() for tag, _ in specs), 60.0
    ), [procutil.output(p) for p in procs]
    (barrier / "go").touch()
    return procs, barrier


@pytest.mark.timeout(120)
def test_two_runs_at_once_get_different_domains_and_do_not_see_each_other(processes, tmp_path):
    DOMAIN = int(os.environ["ROS_DOMAIN_ID"])  # this test's own (test/conftest.py)
    specs = [("run_a", "claim"), ("run_b", "claim"), ("ctl_a", "fixed"), ("ctl_b", "fixed")]
    procs, _ = _run_children(processes, tmp_path, specs)
    for proc in procs:
        proc.wait(SPIN + 60.0)
        assert proc.returncode == 0, procutil.output(proc)
    a, b, ctl_a, ctl_b = (_report(p) for p in procs)
    print(f"domains: run_a {a['domain']}, run_b {b['domain']}, this run {DOMAIN}")

    assert a["domain"] != b["domain"]
    assert DOMAIN not in (a["domain"], b["domain"])
    assert a["range"] == b["range"] == "LOCALHOST"
    assert "iso_run_a" in a["nodes"] and "iso_run_b" in b["nodes"]  # each sees itself
    assert "iso_run_b" not in a["nodes"] and "iso_run_a" not in b["nodes"]
    assert a["heard"] == ["run_a"] and b["heard"] == ["run_b"]
    assert not any(n.startswith("iso_ctl") for n in a["nodes"] + b["nodes"])
    # the control: in one domain they do see and hear each other
    assert ctl_a["domain"] == ctl_b["domain"] == DOMAIN
    assert "iso_ctl_b" in ctl_a["nodes"] and "iso_ctl_a" in ctl_b["nodes"]
    assert ctl_a["heard"] == ctl_b["heard"] == ["ctl_a", "ctl_b"]


@pytest.mark.timeout(60)
def test_simultaneous_claims_never_share_a_domain(processes, tmp_path):
    """Six claims at the same instant, all trying the ids in the same order; then all
    six are killed (SIGKILL) and a seventh claim gets the first of their ids again: a
    dead run's lock does not leak its domain."""
    DOMAIN = int(os.environ["ROS_DOMAIN_ID"])
    specs = [(f"h{i}", "hold") for i in range(6)]
    procs, barrier = _run_children(processes, tmp_path, specs)
    assert procutil.wait_until(lambda: all("{" in procutil.output(p) for p in procs), 30.0)
    domains = [_report(p)["domain"] for p in procs]
    print(f"domains: {domains} (this run {DOMAIN})")
    assert len(set(domains)) == len(domains), domains
    assert DOMAIN not in domains and all(d in DOMAIN_IDS for d in domains)

    for proc in procs:
        procutil.stop(proc, signal.SIGKILL)
    order = list(DOMAIN_IDS)
    random.Random(12345).shuffle(order)  # the children's order
    again_dir = tmp_path / "again"
    again_dir.mkdir()
    (again,), again_barrier = _run_children(processes, again_dir, [("h6", "hold")])
    assert procutil.wait_until(lambda: "{" in procutil.output(again), 30.0)
    (again_barrier / "done").touch()
    domain = _report(again)["domain"]
    # (another run on this machine may have taken it meanwhile: then a later one)
    assert order.index(domain) <= min(order.index(d) for d in domains), (domain, domains)
