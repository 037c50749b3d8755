"""The install layout that upstream `ros2 run <pkg> <exe>` needs, in real installs.

ros2cli cannot be installed here, so this checks what `ros2 run` uses: the package is
found by ament_index_python under AMENT_PREFIX_PATH, `<prefix>/lib/<pkg>` holds one
executable per node (ros2pkg's get_executable_paths), and running one starts the node
(it appears in the ROS graph). Both `pip install` and `pip install -e`, each package
from a copy of its folder outside the workspace: a package builds on its own.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import procutil
import pytest
from rosutil import Graph

from theodolite_common import isolation

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {
    "theodolite_plant": ["plant"],
    "adrc_controller": ["controller"],
    "pso_tuner": ["tuner"],
    "theodolite_foxglove": ["live"],
    "theodolite_bag": ["record"],
    "theodolite_report": [],
    "theodolite_common": [],
}
NODE_ARGS = {"live": ["-p", "port:=0"]}  # any free port: other runs may hold 8765


def _pip_install(prefix: Path, pkgs, editable: bool):
    """Each package from a copy of its own folder, all in one pip command (one start-up
    of pip; each is still built on its own, from its copy)."""
    sources = []
    for pkg in pkgs:
        # build leftovers stay behind: the copy holds what a checkout of the package has
        source = prefix.parent / f"{prefix.name}-src" / pkg
        junk = shutil.ignore_patterns("build", "*.egg-info", "__pycache__")
        shutil.copytree(ROOT / "src" / pkg, source, ignore=junk, symlinks=True)
        sources += ["-e", str(source)] if editable else [str(source)]
    cmd = [
        sys.executable,
        "-m",
        "pip",
        "install",
        "-q",
        "--no-deps",
        "--no-build-isolation",
        "--ignore-installed",  # never uninstall the project's own venv install
        "--prefix",
        str(prefix),
    ]
    subprocess.run(cmd + sources, check=True, cwd=prefix, capture_output=True)


@pytest.fixture(scope="module", params=["normal", "editable"])
def prefix(request, tmp_path_factory):
    prefix = tmp_path_factory.mktemp(f"prefix-{request.param}")
    _pip_install(prefix, list(PACKAGES), request.param == "editable")
    return prefix


def _executables(prefix: Path, pkg: str) -> list[str]:
    """ros2pkg.api.get_executable_paths, with the index lookup ros2 run does first."""
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix))
    found = subprocess.run(
        [
            sys.executable,
            "-c",
            f"from ament_index_python.packages import get_package_prefix as g; print(g({pkg!r}))",
        ],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    assert Path(found) == prefix
    base = prefix / "lib" / pkg
    return sorted(p.name for p in base.iterdir() if p.is_file() and os.access(p, os.X_OK))


@pytest.mark.parametrize("pkg", list(PACKAGES))
def test_layout(prefix, pkg):
    marker = prefix / "share/ament_index/resource_index/packages" / pkg
    assert marker.is_file()
    assert (prefix / "share" / pkg / "package.xml").read_text().count(f"<name>{pkg}</name>") == 1
    if PACKAGES[pkg]:
        assert _executables(prefix, pkg) == sorted(PACKAGES[pkg])


def _site_packages(prefix: Path) -> str:
    rel = Path(sysconfig.get_path("purelib")).relative_to(sys.prefix)
    return str(prefix / rel)


@pytest.fixture(scope="module")
def started(prefix, tmp_path_factory) -> dict[str, tuple[bool, str]]:
    """Every executable of the prefix started at once (as a user's terminals would),
    each until it is in the ROS graph or has exited, then all stopped: exe -> (up and
    running when seen, its output). A ROS domain of the fixture's own: the module's
    tests each have one of theirs (conftest.py)."""
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix), PYTHONPATH=_site_packages(prefix))
    domain = isolation.claim_domain(env)
    cwd = tmp_path_factory.mktemp("started")  # the tuner starts its bag where it runs
    names = {exe: f"layout_probe_{exe}_{os.getpid()}" for es in PACKAGES.values() for exe in es}
    pkg_of = {exe: pkg for pkg, es in PACKAGES.items() for exe in es}
    try:
        with procutil.ProcessGroup() as group:
            graph = Graph(domain_id=domain)
            try:
                procs = {
                    exe: group.start(
                        [str(prefix / "lib" / pkg_of[exe] / exe), "--ros-args", "-r"]
                        + [f"__node:={name}", *NODE_ARGS.get(exe, [])],
                        env=env,
                        cwd=cwd,
                    )
                    for exe, name in names.items()
                }

                def settled():
                    seen = graph.node_names()
                    return all(p.poll() is not None or names[e] in seen for e, p in procs.items())

                procutil.wait_until(settled, 60.0, 0.2)
                seen = graph.node_names()
                return {
                    exe: (p.poll() is None and names[exe] in seen, procutil.output(p))
                    for exe, p in procs.items()
                }
            finally:
                graph.close()
    finally:
        isolation.release_domain(domain)


@pytest.mark.parametrize("pkg,exe", [(p, e) for p, es in PACKAGES.items() for e in es])
def test_executable_starts_node(started, pkg, exe):
    up, output = started[exe]
    assert up, f"{pkg}/{exe}:\n{output}"
