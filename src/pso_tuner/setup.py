"""ament_python package pso_tuner; tools/ament_setup.py explains the install layout."""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "tools"))
import ament_setup  # noqa: E402

ament_setup.package(
    "pso_tuner",
    "Batch closed-loop simulator, scenarios, PSO tuning, plant identification, loop "
    "analysis and the tuner node for the theodolite servo.",
    HERE,
    # `ros2 run pso_tuner <key>` runs console script <value>
    nodes={"tuner": "theodolite-tuner"},
    scripts={
        "theodolite-tuner": "pso_tuner.tuner_node:main",
        "theodolite-demo": "pso_tuner.demo:main",
        "theodolite-identify": "pso_tuner.identify_tool:main",
        "theodolite-analyze": "pso_tuner.analyze_tool:_main_safe",
    },
)
