"""Shared setup.py logic for the workspace's ament_python packages.

One place for the two things pip does not do on its own (see
../shared/notes/ros-platform.md and README "Installing"):

* ``ros2 run <pkg> <exe>`` runs ``<prefix>/lib/<pkg>/<exe>``, but a wheel puts
  console scripts in ``<prefix>/bin`` only. Each node therefore also gets a tiny
  shell wrapper in ``lib/<pkg>`` (installed as data) that execs the console script.
  The same wrapper works under ``colcon build``, whose prefix has the same shape.
* ``pip install -e`` with setuptools installs no ``data_files`` (setuptools
  issue 3399), so the ament index marker, ``package.xml`` and the wrappers would be
  missing. ``EditableWheel`` runs ``install_data`` into the environment's prefix.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from setuptools.command.editable_wheel import editable_wheel

WRAPPER = """#!/bin/sh
# Installed so that `ros2 run {pkg} {exe}` finds the node; runs the console script.
exec "$(dirname "$0")/../../bin/{script}" "$@"
"""


def wrapper_files(pkg: str, nodes: dict[str, str], build_dir: Path) -> list[str]:
    """Write one executable wrapper per node; return their paths for data_files."""
    out = build_dir / "ros2_run" / pkg
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for exe, script in nodes.items():
        f = out / exe
        f.write_text(WRAPPER.format(pkg=pkg, exe=exe, script=script))
        f.chmod(f.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
        paths.append(os.path.relpath(f, build_dir.parent))
    return paths


def data_files(pkg: str, nodes: dict[str, str], here: Path, extra=()) -> list:
    files = [
        ("share/ament_index/resource_index/packages", [f"resource/{pkg}"]),
        (f"share/{pkg}", ["package.xml"]),
    ]
    if nodes:
        files.append((f"lib/{pkg}", wrapper_files(pkg, nodes, here / "build")))
    files.extend(extra)
    return files


class EditableWheel(editable_wheel):
    """Editable install that also installs data_files (setuptools issue 3399).

    editable_wheel installs a category only if the distribution has
    ``has_<category>``; distutils names it ``has_data_files``, so data is skipped.
    Supplying the alias puts the files in the wheel's ``.data`` directory, where pip
    installs (and uninstalls) them like any other file.
    """

    def run(self):
        self.distribution.has_data = self.distribution.has_data_files
        super().run()


def console_scripts(entry: dict[str, str]) -> list[str]:
    return [f"{name}={target}" for name, target in entry.items()]


def package(name: str, description: str, here: Path, nodes=None, scripts=None):
    """Call setuptools.setup for one workspace package (colcon runs this too)."""
    from setuptools import find_packages, setup

    nodes = nodes or {}
    os.chdir(here)  # data_files and packages are relative to the package folder
    setup(
        name=name,
        version="0.1.0",
        packages=find_packages(where=str(here), exclude=["test", "test.*"]),
        package_data={name: ["data/*", "scenarios/*"]},
        data_files=data_files(name, nodes, here),
        install_requires=["setuptools"],
        zip_safe=False,
        maintainer="theodolite-servo maintainers",
        description=description,
        license="Apache-2.0",
        entry_points={"console_scripts": console_scripts(scripts or {})},
        cmdclass={"editable_wheel": EditableWheel},
    )
