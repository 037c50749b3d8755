"""Documentation that is generated from the code must match the code."""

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
