"""The scratch venv that holds colcon for test_colcon.py, made once per machine, pin set
and project venv (under the temp folder, ~30-70 s). scripts/test.sh makes it before
pytest starts, as set-up, like the .venv itself; a bare ``pytest`` makes it on first use.

Why a venv of its own: colcon-core 0.21 wants setuptools < 80, which the project's .venv
pins at 80.x (../shared/notes/ros-platform.md), and that venv has the packages installed
editable, which would hide a broken colcon install. The scratch venv sees the project's
pinned dependencies (rclpy, numpy, numba, ...) through one path line to the .venv's
site-packages, whose .pth files it does not run: the venv's editable installs of the
workspace packages stay invisible, so every workspace module a build, a node or a test
imports comes from the colcon install.

    python test/colcon_env.py    # make it now (prints its path)
"""

from __future__ import annotations

import fcntl
import hashlib
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# colcon from PyPI, with the setuptools it accepts; everything else as pinned in
# requirements.txt (colcon pulls pytest and PyYAML, the same pins then)
COLCON_PINS = ["colcon-common-extensions==0.3.0", "setuptools==79.0.1"]


def venv_site() -> str:
    """The project venv's site-packages (the interpreter running this)."""
    return sysconfig.get_path("purelib")


def _requirements() -> str:
    return "\n".join(
        line.split("#")[0].strip()
        for line in (ROOT / "requirements.txt").read_text().splitlines()
        if line.split("#")[0].strip()
    )


def ensure_venv() -> Path:
    """The scratch venv with colcon, made now if this machine has none for these pins."""
    requirements = _requirements()
    key = hashlib.sha256(
        "\n".join([sys.version, sys.prefix, requirements, *COLCON_PINS]).encode()
    ).hexdigest()[:16]
    venv = Path(tempfile.gettempdir()) / f"theodolite-colcon-{key}"
    ready = venv / ".ready"
    with open(f"{venv}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another run may be making it right now
        if not ready.exists():
            print(f"colcon_env: making {venv} (once per machine and pin set)", file=sys.stderr)
            _make(venv, requirements)
            ready.write_text(key)
    return venv


def _make(venv: Path, requirements: str) -> None:
    shutil.rmtree(venv, ignore_errors=True)
    base = getattr(sys, "_base_executable", sys.executable)
    subprocess.run([base, "-m", "venv", str(venv)], check=True, capture_output=True)
    constraints = venv / "constraints.txt"
    constraints.write_text(
        "".join(
            line + "\n"
            for line in requirements.splitlines()
            if not line.lower().startswith("setuptools")
        )
    )
    pip = [str(venv / "bin/python"), "-m", "pip", "install", "-q"]
    done = subprocess.run(
        [*pip, "-c", str(constraints), *COLCON_PINS], capture_output=True, text=True, timeout=900
    )
    if done.returncode != 0:
        raise RuntimeError(f"pip could not install colcon: {done.stderr[-3000:]}")
    site = Path(sysconfig.get_path("purelib", vars={"base": str(venv)}))
    # a bare path line: the .venv's .pth files (its editable installs) do not run
    (site / "_theodolite_venv.pth").write_text(venv_site() + "\n")


if __name__ == "__main__":
    try:
        print(ensure_venv())
    except (OSError, RuntimeError, subprocess.SubprocessError) as e:
        sys.exit(f"colcon_env: {e}")
