"""The tuning's layout: settings under their own name (the old names still work), a
scenario's [tuning] table read as [pso] is, and no module of src/ importing itself
back through others (imports inside functions included)."""

from __future__ import annotations

import ast
import collections
from pathlib import Path

import pytest

from pso_tuner import optimizers, pso, scenario, settings

SRC = Path(__file__).resolve().parents[3] / "src"


def test_settings_names_and_aliases():
    assert settings.PSOSettings is settings.OptimizerSettings is pso.PSOSettings
    assert settings.PSOResult is settings.OptimizerResult is pso.PSOResult
    assert settings.OptimizerSettings(method="de").budget == 250 * 30
    assert set(settings.METHOD_NAMES) == set(optimizers.METHODS)


def _s4_with(table_name: str) -> dict:
    return {
        "extends": "S4",
        table_name: {"method": "de", "iterations": 7, "seed": 3},
    }


def test_tuning_table_reads_as_pso():
    a = scenario.from_dict(_s4_with("tuning"))
    b = scenario.from_dict(_s4_with("pso"))
    assert a.pso == b.pso
    assert (a.pso.method, a.pso.iterations, a.pso.seed) == ("de", 7, 3)
    assert a.pso.upper == scenario.load("S4").pso.upper  # the rest from S4's [pso]
    assert a.pso_tune == "proposed"


def test_tuning_and_pso_together_refused():
    data = {**_s4_with("tuning"), "pso": {"seed": 1}}
    with pytest.raises(scenario.ScenarioError, match=r"\[tuning\] or its older name \[pso\]"):
        scenario.from_dict(data)


def _module_name(path: Path) -> str | None:
    parts = path.relative_to(SRC).with_suffix("").parts
    if len(parts) < 3 or parts[0] != parts[1]:
        return None  # setup.py, a package's test folder
    name = ".".join(parts[1:])
    return name.removesuffix(".__init__")


def _imports(name: str, tree: ast.AST, known: set[str]) -> set[str]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = name.rsplit(".", node.level)[0] if node.level else ""
            mod = ".".join(p for p in (base, node.module or "") if p)
            out |= {mod, *(f"{mod}.{a.name}" for a in node.names)}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return (out & known) - {name}


def test_no_import_circle_in_src():
    files = {}
    for path in SRC.rglob("*.py"):
        if "test" not in path.parts and (name := _module_name(path)):
            files[name] = path
    graph = collections.defaultdict(set)
    for name, path in files.items():
        graph[name] = _imports(name, ast.parse(path.read_text(encoding="utf-8")), set(files))
    circles = []
    for start in files:  # every module reached back from itself
        todo, seen = list(graph[start]), set()
        while todo:
            m = todo.pop()
            if m == start:
                circles.append(start)
                break
            if m not in seen:
                seen.add(m)
                todo.extend(graph[m])
    assert not circles, f"modules that import themselves back: {sorted(circles)}"
