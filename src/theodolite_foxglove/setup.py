"""ament_python package theodolite_foxglove; tools/ament_setup.py explains the install layout."""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "tools"))
import ament_setup  # noqa: E402

ament_setup.package(
    "theodolite_foxglove",
    "The running servo loop in the Foxglove app over its WebSocket protocol, and "
    "Foxglove layouts for live and recorded runs.",
    HERE,
    # `ros2 run theodolite_foxglove <key>` runs console script <value>
    nodes={"live": "theodolite-live"},
    scripts={
        "theodolite-live": "theodolite_foxglove.live_node:main",
        "theodolite-layouts": "theodolite_foxglove.layouts:main",
    },
)
