"""ament_python package theodolite_bag; tools/ament_setup.py explains the install layout."""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "tools"))
import ament_setup  # noqa: E402

ament_setup.package(
    "theodolite_bag",
    "Recording the servo loop to rosbag2 MCAP, and reading, plotting, exporting and "
    "recovering such bags.",
    HERE,
    # `ros2 run theodolite_bag <key>` runs console script <value>
    nodes={"record": "theodolite-record"},
    scripts={
        "theodolite-record": "theodolite_bag.record_tool:main",
        "theodolite-bag": "theodolite_bag.bag_tool:main",
    },
)
