"""A 20 s version of the soak (benchmarks/soak.py): plant, controller and
``theodolite-record`` as processes at 1 kHz realtime, in this test's ROS domain.

Asserted: each process's RSS grows by less than 20 MB over the measured 20 s (after a
5 s warm-up), and every loop topic is complete: no gap in the DDS publication sequence
numbers the recorder saw, the same count in the bag for the recorder, rosbags and the
MCAP summary, plant_truth's model-time index without a gap or repeat, encoder stamps on
the 1 ms grid, controller_state stamps increasing and on the encoder's. The full
10-minute run is ``.venv/bin/python benchmarks/soak.py`` (its results go to
BENCHMARKS.md).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SOAK = Path(__file__).resolve().parents[1] / "benchmarks" / "soak.py"


def _soak_module():
    spec = importlib.util.spec_from_file_location("soak_benchmark", SOAK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.realtime
@pytest.mark.timeout(300)
def test_soak_20_s(tmp_path):
    soak = _soak_module()
    result = soak.run(duration=20.0, warmup=5.0, out_dir=tmp_path, sample_every=2.0)
    print(soak.table(result))
    for name, m in result["memory_kb"].items():
        assert m["growth"] < 20 * 1024, f"{name} grew {m['growth'] / 1024:.1f} MB"
    assert result["verdict"] == {}, result["verdict"]
    # the loop really ran at 1 kHz: the bag spans the measured window and more
    assert result["bag"]["rows"]["/plant_truth"] > 0.3 * 1000 * 25
