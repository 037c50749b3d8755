"""Documentation that is generated from the code must match the code."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_parameter_reference_is_current():
    res = subprocess.run(
        [sys.executable, str(ROOT / "tools/param_docs.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr


def test_speed_figures_are_a_benchmark_run_not_typed():
    # docs/report/SPEED.md holds figures only inside the block pso_speed.py writes
    text = (ROOT / "docs" / "report" / "SPEED.md").read_text()
    head, rest = text.split("<!-- pso_speed.py --markdown: begin -->", 1)
    block, tail = rest.split("<!-- pso_speed.py --markdown: end -->", 1)
    assert "batch PSO:" in block and "ratio scalar / batch:" in block and "load average" in block
    typed = re.findall(r"\d+\.\d+ ?(?:s|ms|x|×|%)\b", head + tail)
    assert not typed, f"figures outside the generated block: {typed}"
