"""Record bags/sample/: a small bag of the project's own graph (plant, controller and
tuner in one process, lockstep), an online PSO of 2 x 2 live episodes of 0.5 s on S4.
The inspection tests (test/test_bag_tool.py) read it.

    .venv/bin/python tools/record_sample_bag.py
"""

import shutil
import sys
import threading
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from adrc_controller.controller_node import ControllerNode
from pso_tuner.tuner_node import Tuner
from theodolite_common.isolation import claim_domain
from theodolite_plant.plant_node import PlantNode

OUT = Path(__file__).resolve().parents[1] / "bags" / "sample"


def main() -> int:
    claim_domain()
    shutil.rmtree(OUT, ignore_errors=True)
    rclpy.init()
    sim = Parameter("use_sim_time", value=True)
    plant = PlantNode(parameter_overrides=[sim, Parameter("clock_mode", value="lockstep")])
    controller = ControllerNode(parameter_overrides=[sim])
    tuner = Tuner(
        parameter_overrides=[
            sim,
            Parameter("mode", value="online"),
            Parameter("iterations", value=2),
            Parameter("particles", value=2),
            Parameter("episode_duration", value=0.5),
            Parameter("bag", value=str(OUT)),
            Parameter("seed", value=7),
        ]
    )
    ex = SingleThreadedExecutor()
    for n in (plant, controller, tuner):
        ex.add_node(n)
    spin = threading.Thread(target=ex.spin, daemon=True)
    spin.start()
    while tuner.result is None:
        time.sleep(0.1)
    tuner.shutdown()
    ex.shutdown()
    spin.join(5)
    for extra in ("summary.json", "tuned.yaml", "before_after.png"):
        (OUT / extra).unlink(missing_ok=True)  # the bag only
    rclpy.try_shutdown()
    print(f"wrote {OUT}: {sum(f.stat().st_size for f in OUT.iterdir()) / 1e6:.2f} MB")
    return 0 if "error" not in tuner.result else 1


if __name__ == "__main__":
    sys.exit(main())
