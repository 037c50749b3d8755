"""Record bags/sample/: a small bag of the project's own graph (plant, controller and
tuner in one process, lockstep), an online PSO of 2 x 2 live episodes of 0.5 s on S4.
The inspection tests (test/test_bag_tool.py) read it.

    .venv/bin/python tools/record_sample_bag.py
"""

import shutil
import sys
from pathlib import Path

from theodolite_common.isolation import claim_domain

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))
import rosutil  # noqa: E402 (the tests' helpers: the same graph test_tuner.py tunes)

OUT = ROOT / "bags" / "sample"


def main() -> int:
    claim_domain()
    shutil.rmtree(OUT, ignore_errors=True)
    with rosutil.ros_context() as ctx:
        tuner = rosutil.tune_online(ctx, OUT, particles=2, seed=7)
    for extra in ("summary.json", "tuned.yaml", "before_after.png"):
        (OUT / extra).unlink(missing_ok=True)  # the bag only
    print(f"wrote {OUT}: {sum(f.stat().st_size for f in OUT.iterdir()) / 1e6:.2f} MB")
    return 0 if "error" not in tuner.result else 1


if __name__ == "__main__":
    sys.exit(main())
