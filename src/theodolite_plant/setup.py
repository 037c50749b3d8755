"""ament_python package theodolite_plant; tools/ament_setup.py explains the install layout."""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "tools"))
import ament_setup  # noqa: E402

ament_setup.package(
    "theodolite_plant",
    "Theodolite DC torque motor model (Stribeck friction, stiction, cogging, load) "
    "and the plant node that emulates the servo hardware.",
    HERE,
    # `ros2 run theodolite_plant <key>` runs console script <value>
    nodes={"plant": "theodolite-plant"},
    scripts={"theodolite-plant": "theodolite_plant.plant_node:main"},
)
