"""ament_python package adrc_controller; tools/ament_setup.py explains the install layout."""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "tools"))
import ament_setup  # noqa: E402

ament_setup.package(
    "adrc_controller",
    "ADRC (TD, ESO, NLSEF) and NTSM control laws for the theodolite servo, "
    "and the 1 kHz controller node.",
    HERE,
    # `ros2 run adrc_controller <key>` runs console script <value>
    nodes={"controller": "theodolite-controller"},
    scripts={"theodolite-controller": "adrc_controller.controller_node:main"},
)
