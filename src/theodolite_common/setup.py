"""ament_python package theodolite_common; tools/ament_setup.py explains the install layout."""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "tools"))
import ament_setup  # noqa: E402

ament_setup.package(
    "theodolite_common",
    "Shared parameter schema, units and ROS glue for the theodolite servo workspace.",
    HERE,
    # `ros2 run theodolite_common <key>` runs console script <value>
    nodes={},
    scripts={},
)
