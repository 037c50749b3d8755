"""ament_python package theodolite_report; tools/ament_setup.py explains the install layout."""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "tools"))
import ament_setup  # noqa: E402

ament_setup.package(
    "theodolite_report",
    "The report that reproduces the paper's scenarios S1..S4 on the batch simulator.",
    HERE,
    nodes={},
    scripts={"theodolite-reproduce": "theodolite_report.reproduce:main"},
)
