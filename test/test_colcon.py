"""The workspace as a colcon workspace, with colcon from PyPI (README "With a full ROS 2
Jazzy install"): `colcon build --symlink-install` and `colcon build` of src/ into a
scratch folder, every node started from that install, and `colcon test` running every
package's own tests. Also: each package.xml names every module its package imports.

colcon lives in a scratch venv of its own (colcon_env.py says why and how): every
workspace module a build, a node or a test imports comes from the colcon install, and
the tests check that. A build starts with the JIT caches src/ holds (numba checks each
against its source file, so a stale one is compiled again): five nodes starting at once
would each compile the same kernels, and `colcon test` once more per package.
"""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import colcon_env
import procutil
import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
NODES = {  # package -> its `ros2 run` executables
    "theodolite_plant": ["plant"],
    "adrc_controller": ["controller"],
    "pso_tuner": ["tuner"],
    "theodolite_bag": ["record"],
    "theodolite_foxglove": ["live"],
    "theodolite_report": [],
    "theodolite_common": [],
}
NODE_ARGS = {"live": ["-p", "port:=0"]}  # any free port: other runs may hold 8765

# builds and `colcon test` run far past 120 s; the longest module, so it starts first
pytestmark = [pytest.mark.timeout(1500), pytest.mark.long]


# --- package.xml against the imports ------------------------------------------------

#: third-party modules -> rosdep key (rosdistro rosdep/python.yaml); None: no key there,
#: the package.xml names the PyPI distribution in a comment instead
ROSDEP = {
    "numpy": "python3-numpy",
    "numba": "python3-numba",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm",
    "scipy": "python3-scipy",
    "control": "python-control-pip",
    "rosbags": "python3-rosbags-pip",
    "PIL": "python3-pil",
    "websockets": "python3-websockets",
    "hypothesis": "python3-hypothesis",
    "pytest": "python3-pytest",
    "mcap": None,
    "foxglove": None,
    "dask": None,
}
PYPI_ONLY = {"mcap": "mcap", "foxglove": "foxglove-sdk", "dask": "dask[distributed]"}
ROS_PACKAGES = {
    "rclpy",
    "rcl_interfaces",
    "std_msgs",
    "sensor_msgs",
    "std_srvs",
    "rosgraph_msgs",
    "builtin_interfaces",
}


def _imports(folder: Path) -> set[str]:
    found = set()
    for f in folder.rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.Import):
                found.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return found - set(sys.stdlib_module_names)


def _key(module: str) -> str | None:
    if module in NODES or module in ROS_PACKAGES:
        return module
    if module not in ROSDEP:
        pytest.fail(f"{module}: unknown to this test; add its rosdep key to ROSDEP")
    return ROSDEP[module]


@pytest.mark.parametrize("pkg", list(NODES))
def test_package_xml_names_every_import(pkg):
    xml = (SRC / pkg / "package.xml").read_text()
    root = ET.fromstring(xml)
    runtime = {e.text for tag in ("depend", "exec_depend") for e in root.iter(tag)}
    testing = runtime | {e.text for e in root.iter("test_depend")}
    comments = " ".join(re.findall(r"<!--(.*?)-->", xml, re.S))
    missing = []
    for where, declared in (((SRC / pkg / pkg), runtime), ((SRC / pkg / "test"), testing)):
        for module in sorted(_imports(where) - {pkg}) if where.is_dir() else []:
            key = _key(module)
            if key is None:
                if f"pip install {PYPI_ONLY[module]}" not in comments:
                    missing.append(f"{module} (comment: pip install {PYPI_ONLY[module]})")
            elif key not in declared:
                missing.append(f"{key} (imported in {where.name}/)")
    assert not missing, f"{pkg}/package.xml lacks: {', '.join(missing)}"


# --- the scratch colcon ---------------------------------------------------------------


def _ros_library_path() -> str:
    """What the ROS wheels' start-up hook puts on LD_LIBRARY_PATH (it runs only for the
    .venv's own interpreter; the scratch one gets it from here)."""
    libs = [str(Path(sys.prefix) / "lib")]
    libs += sorted(str(p) for p in Path(colcon_env.venv_site()).glob("ros_*.libs"))
    old = os.environ.get("LD_LIBRARY_PATH", "")
    return os.pathsep.join(libs + ([old] if old else []))


def _base_env() -> dict[str, str]:
    """This run's environment (ROS domain and localhost-only discovery from
    ../conftest.py), without anything that points at the .venv's workspace packages."""
    env = dict(os.environ)
    for var in ("PYTHONPATH", "AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "VIRTUAL_ENV"):
        env.pop(var, None)
    env["LD_LIBRARY_PATH"] = _ros_library_path()
    return env


@pytest.fixture(scope="module")
def colcon_venv() -> Path:
    """The scratch venv with colcon (colcon_env.py; scripts/test.sh makes it as set-up)."""
    return colcon_env.ensure_venv()


def _in_this_tests_domain(env: dict) -> dict:
    """``env`` (kept by a module fixture) with the ROS domain of the test running now:
    each test has a domain of its own (conftest.py)."""
    return {**env, "ROS_DOMAIN_ID": os.environ["ROS_DOMAIN_ID"]}


def _run(cmd, env, cwd, timeout=900):
    env = _in_this_tests_domain(env)
    done = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{cmd}:\n{done.stdout[-6000:]}\n{done.stderr[-3000:]}"
    return done


class Workspace:
    def __init__(self, root: Path, venv: Path, kind: str):
        self.root, self.venv, self.kind = root, venv, kind
        self.python = venv / "bin/python"
        self.env = _base_env()
        self.env["COLCON_HOME"] = str(root / "colcon_home")  # no user defaults
        self.env["PATH"] = f"{venv / 'bin'}{os.pathsep}{self.env.get('PATH', '')}"

    def colcon(self, *args, timeout=900):
        base = ["--base-paths", str(SRC), "--build-base", "build", "--install-base", "install"]
        verb, *rest = args
        cmd = [str(self.venv / "bin/colcon"), "--log-base", "log", verb, *base, *rest]
        return _run(cmd, self.env, self.root, timeout)

    def sourced_env(self) -> dict[str, str]:
        """The environment after `source install/setup.bash`, as a user has it."""
        out = subprocess.run(
            ["bash", "-c", "source install/setup.bash && env -0"],
            env=self.env,
            cwd=self.root,
            capture_output=True,
            check=True,
        ).stdout
        return dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)


def _warm_jit_cache(root: Path) -> None:
    """Copy each package's numba caches from src/ next to the workspace's copies of its
    modules (install/ and build/); none there (a fresh clone) is no error. numba takes a
    cache for a module whose mtime and size are the cached ones, and colcon's copy keeps
    mtimes to the second only: each copy of a module gets its source's mtime back."""
    for pkg in NODES:
        caches = sorted((SRC / pkg / pkg / "__pycache__").glob("*.nb[ic]"))
        for init in root.glob(f"*/{pkg}/**/{pkg}/__init__.py") if caches else ():
            if init.parent.resolve() == (SRC / pkg / pkg).resolve():
                continue  # a symlinked folder: the caches are src/'s own already
            (init.parent / "__pycache__").mkdir(exist_ok=True)
            for f in caches:
                shutil.copy2(f, init.parent / "__pycache__" / f.name)
            for module in (SRC / pkg / pkg).glob("*.py"):
                copy = init.parent / module.name
                if copy.is_file() and copy.read_bytes() == module.read_bytes():
                    st = module.stat()
                    os.utime(copy, ns=(st.st_atime_ns, st.st_mtime_ns))


def _build(kind, colcon_venv, tmp_path_factory) -> Workspace:
    ws = Workspace(tmp_path_factory.mktemp(f"colcon-{kind}"), colcon_venv, kind)
    ws.colcon("build", *(["--symlink-install"] if kind == "symlink-install" else []))
    _warm_jit_cache(ws.root)
    ws.sourced = ws.sourced_env()
    return ws


@pytest.fixture(scope="module")
def symlink_ws(colcon_venv, tmp_path_factory):
    return _build("symlink-install", colcon_venv, tmp_path_factory)


@pytest.fixture(scope="module")
def copy_ws(colcon_venv, tmp_path_factory):
    return _build("install", colcon_venv, tmp_path_factory)


@pytest.fixture(params=["symlink_ws", "copy_ws"])
def workspace(request) -> Workspace:
    return request.getfixturevalue(request.param)


PROBE = """
import importlib, importlib.metadata as md, json, sys
from ament_index_python.packages import get_package_prefix
out = {}
for pkg in sys.argv[1:]:
    dist = md.distribution(pkg.replace("_", "-"))
    out[pkg] = [importlib.import_module(pkg).__file__, str(dist._path), get_package_prefix(pkg)]
print(json.dumps(out))
"""


def test_packages_come_from_the_colcon_install(workspace):
    """Modules, their metadata (what a console script loads its entry point from) and
    the ament index all resolve into the scratch workspace, none into src/ or .venv."""
    import json

    ws = workspace
    # the scratch interpreter does not see the .venv's editable installs at all
    alone = subprocess.run(
        [str(ws.python), "-c", "import theodolite_plant"], env=ws.env, capture_output=True
    )
    assert alone.returncode != 0, "the scratch venv imports the .venv's workspace packages"
    done = _run([str(ws.python), "-c", PROBE, *NODES], ws.sourced, ws.root / "log")
    for pkg, (module, metadata, prefix) in json.loads(done.stdout).items():
        for path in (module, metadata):
            assert Path(path).is_relative_to(ws.root), (pkg, path)
        assert Path(prefix) == ws.root / "install" / pkg
        assert (Path(prefix) / "share" / pkg / "package.xml").is_file()
        assert (Path(prefix) / "share/ament_index/resource_index/packages" / pkg).is_file()


def _ament_prefix(env, pkg) -> Path:
    """The prefix `ros2 run` takes a package from: the first in AMENT_PREFIX_PATH that
    has its ament index marker."""
    for prefix in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if (Path(prefix) / "share/ament_index/resource_index/packages" / pkg).is_file():
            return Path(prefix)
    pytest.fail(f"{pkg} not in the ament index of {env.get('AMENT_PREFIX_PATH')}")


def test_every_node_starts_from_the_colcon_install(workspace, ros_graph, tmp_path):
    """`ros2 run <pkg> <exe>` runs <prefix>/lib/<pkg>/<exe> of the package's prefix in
    AMENT_PREFIX_PATH: here each of them, all at once, until each is in the ROS graph."""
    ws = workspace
    names = {}
    with procutil.ProcessGroup() as group:
        for pkg, exes in NODES.items():
            prefix = _ament_prefix(ws.sourced, pkg)
            found = sorted(
                p.name for p in (prefix / "lib" / pkg).glob("*") if os.access(p, os.X_OK)
            )
            assert found == sorted(exes), (pkg, found)
            for exe in exes:
                name = f"colcon_probe_{exe}_{os.getpid()}"
                cmd = [str(prefix / "lib" / pkg / exe), "--ros-args", "-r", f"__node:={name}"]
                names[name] = group.start(
                    cmd + NODE_ARGS.get(exe, []),
                    env=_in_this_tests_domain(ws.sourced),
                    cwd=tmp_path,
                )

        def all_up():
            return any(p.poll() is not None for p in names.values()) or set(names) <= (
                ros_graph.node_names()
            )

        procutil.wait_until(all_up, 120.0, 0.25)
        seen = ros_graph.node_names()
        for name, proc in names.items():
            assert proc.poll() is None and name in seen, f"{name}:\n{procutil.output(proc)}"


def _failures(suite) -> list[str]:
    return [
        f"{case.get('classname')}::{case.get('name')}: {bad.get('message', '')[:300]}"
        for case in suite.iter("testcase")
        for bad in (*case.iter("failure"), *case.iter("error"))
    ]


def test_colcon_test_runs_every_package_tests(symlink_ws, src_tests):
    """`colcon test` runs each package's pytest suite (test extra in setup.py, test
    dependencies in package.xml): every test this run collected from src/<package>/test
    runs there, in the colcon install, and passes. In a run that includes this test
    they run nowhere else (../conftest.py)."""
    ws = symlink_ws
    ws.colcon("test", "--test-result-base", "results", timeout=1200)
    problems = []
    for pkg in NODES:
        xml = ws.root / "results" / pkg / "pytest.xml"
        assert xml.is_file(), f"{pkg}: colcon ran no pytest"
        suite = ET.parse(xml).getroot()
        suite = suite if suite.tag == "testsuite" else suite.find("testsuite")
        tests, skipped = int(suite.get("tests")), int(suite.get("skipped"))
        if tests - skipped != src_tests[pkg] or skipped:
            problems.append(
                f"{pkg}: colcon ran {tests} tests, {skipped} skipped, where this run "
                f"collected {src_tests[pkg]} from src/{pkg}/test"
            )
        problems += [f"{pkg}: {line}" for line in _failures(suite)]
    assert not problems, "\n".join(problems)
