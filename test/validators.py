"""Independent checks of a bag the project wrote: the MCAP validator of pymcap-cli and
a rosbags-convert round trip (MCAP to rosbag2 sqlite3), both as subprocesses."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

BIN = Path(sys.executable).parent


def doctor_errors(mcap_path: Path) -> list[dict]:
    """The findings of severity "error" of ``pymcap-cli doctor`` on ``mcap_path``."""
    res = subprocess.run(
        [str(BIN / "pymcap-cli"), "doctor", "--format", "jsonl", str(mcap_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]
    summary = [x for x in lines if x.get("type") == "summary"]
    assert summary, f"pymcap-cli doctor gave no summary: {res.stderr[-2000:]}"
    return [x for x in lines if x.get("type") == "finding" and x.get("severity") == "error"]


def converted_counts(bag: Path, scratch: Path) -> dict[str, int]:
    """Message count per topic after ``rosbags-convert`` to a sqlite3 rosbag2 bag."""
    from rosbags.rosbag2 import Reader

    dst = scratch / f"{bag.name}-sqlite3"
    res = subprocess.run(
        [str(BIN / "rosbags-convert"), "--src", str(bag), "--dst", str(dst)]
        + ["--dst-storage", "sqlite3"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    with Reader(dst) as reader:
        counts: dict[str, int] = {}
        for conn in reader.connections:
            counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
        return counts
