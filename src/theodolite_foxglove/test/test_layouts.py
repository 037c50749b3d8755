"""The shipped Foxglove layout: up to date with its generator, and its user script
computes what the bag tool computes.

The script is TypeScript for the Foxglove app; here its few type annotations are
stripped (by exact replacements: if the script changes shape, this test says so) and
it runs under node on rows of a real episode of bags/sample, against the bag tool's
aligned data of the same samples (theodolite_plant.model.total_disturbance for the
true disturbance).
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from theodolite_bag.episodes import episodes, plant_config
from theodolite_bag.streams import load
from theodolite_foxglove import layouts

REPO = Path(__file__).resolve().parents[3]
SAMPLE = REPO / "bags" / "sample"
DEG = 180.0 / math.pi
TS_ONLY = [  # (TypeScript, its JavaScript)
    ('import { Input } from "./types.ts";\n', ""),
    ("export const inputs", "const inputs"),
    ("export const output", "const output"),
    ("export default function script(", "function script("),
    ("let truth: Record<string, number> | undefined;", "let truth;"),
    ("function lastRow(msg: any): Record<string, number> {", "function lastRow(msg) {"),
    ("const names: string[] = dims", "const names = dims"),
    ("const row: Record<string, number> = {};", "const row = {};"),
    (
        '  event: Input<"/controller_state"> | Input<"/plant_truth"> | Input<"/encoder">,\n'
        "  vars: Record<string, any>,\n"
        "): Output | undefined {",
        "  event,\n  vars,\n) {",
    ),
    ("(event.message as any)", "event.message"),
]


def as_javascript(source: str) -> str:
    head, rest = source.split("type Output = {", 1)
    source = head + rest.split("};\n", 1)[1]
    for ts, js in TS_ONLY:
        assert ts in source, f"the script no longer has {ts!r}: update TS_ONLY"
        source = source.replace(ts, js)
    return source


def test_committed_layout_is_generated():
    assert layouts.main(["--check", "-o", str(REPO / "docs" / "foxglove" / "servo.json")]) == 0


@pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed")
@pytest.mark.skipif(not (SAMPLE / "metadata.yaml").exists(), reason="no bags/sample")
def test_layout_script_computes_what_the_bag_tool_computes(tmp_path):
    ep = next(e for e in episodes(load(SAMPLE)) if "f_true" in e.data and e.n > 100)
    d = ep.data
    layout = json.loads(layouts.render())
    variables = dict(layout["variables"])
    cfg = plant_config(ep.plant_params)  # the episode's plant, as a user sets it in the app
    variables.update(plant_a=cfg.a, plant_b=cfg.b, plant_J=cfg.J)
    variables["plant_model_per_rad"] = cfg.model_per_rad
    b0 = ep.controller_params.get("b0", variables["b0"])
    variables["b0"] = b0
    rows = [k for k in range(0, ep.n, 7) if np.isfinite(d["z3"][k]) and np.isfinite(d["f_true"][k])]
    events = []
    for k in rows:
        truth = {n[5:]: float(d[n][k]) for n in d if n.startswith("true_")}
        state = {n: float(d[n][k]) for n in ("y", "ref", "u_cmd", "u")}
        # z3 in the controller's units, as it travels
        state["z3"] = float(d["z3"][k]) * variables["controller_model_per_rad"]
        for topic, row in (("/plant_truth", truth), ("/controller_state", state)):
            names = list(row)
            msg = {"layout": {"dim": [{"label": ",".join(names)}]}, "data": list(row.values())}
            events.append({"topic": topic, "message": msg})
        events.insert(-1, {"topic": "/encoder", "message": {"velocity": [float(d["omega"][k])]}})
    script = as_javascript(layout["userScripts"]["servo"]["sourceCode"])
    driver = (
        script
        + "\nconst vars = "
        + json.dumps(variables)
        + ";\nconst out = [];\nfor (const e of "
        + json.dumps(events)
        + ") { const o = script(e, vars); if (o !== undefined) out.push(o); }\n"
        + "console.log(JSON.stringify(out));\n"
    )
    (tmp_path / "run.js").write_text(driver)
    res = subprocess.run(
        ["node", str(tmp_path / "run.js")], capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert len(out) == len(rows)
    got = {key: np.array([o[key] for o in out]) for key in out[0]}
    k = np.array(rows)
    np.testing.assert_allclose(got["angle_deg"], d["y"][k] * DEG, rtol=1e-12)
    np.testing.assert_allclose(got["error_deg"], (d["ref"][k] - d["y"][k]) * DEG, atol=1e-12)
    np.testing.assert_allclose(got["u_applied"], d["true_u_applied"][k], rtol=1e-12)
    np.testing.assert_allclose(got["velocity_deg_s"], d["omega"][k] * DEG, rtol=1e-12)
    np.testing.assert_allclose(got["z3_deg_s2"], d["z3"][k] * DEG, rtol=1e-9)
    np.testing.assert_allclose(got["f_true_deg_s2"], d["f_true"][k] * DEG, rtol=1e-9, atol=1e-9)
    assert np.all(got["limit"] == variables["voltage_limit"])
