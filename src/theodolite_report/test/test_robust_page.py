"""The robust-tuning page: its numbers are the run's (page, JSON and the tunings' own
scores agree), its verdict follows from them, a scenario without a spread is refused
before anything is written, and the committed page meets the issue's goal."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from pso_tuner import scenario
from theodolite_report import robust_page as rp

ROOT = Path(__file__).resolve().parents[3]
COMMITTED = ROOT / "docs" / "report"


def table(text: str) -> dict[str, dict[str, str]]:
    """The result table as {gain set label: {column: cell}}."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("| gain set |"))
    head = [c.strip() for c in lines[start].strip("|").split("|")]
    rows = {}
    for ln in lines[start + 2 :]:
        if not ln.startswith("|"):
            break
        cells = [c.strip() for c in ln.strip("|").split("|")]
        rows[cells[0]] = dict(zip(head, cells, strict=True))
    return rows


def number(cell: str) -> float:
    return float(cell.strip("*"))


def worst_column(rows: dict) -> str:
    return next(k for k in next(iter(rows.values())) if k.startswith("worst of") and "fresh" in k)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("robust")
    assert rp.main(["--out", str(out), "--quick", "--no-progress"]) == 0
    data = json.loads((out / "robust.json").read_text(encoding="utf-8"))
    return out, (out / "ROBUST.md").read_text(encoding="utf-8"), data


def test_quick_page_has_the_table_verdict_and_plot(quick):
    out, text, data = quick
    assert "QUICK MODE" in text
    rows = table(text)
    assert list(rows) == [data["gain_sets"][k]["label"] for k in rp.KEYS]
    assert len(rows) == 3
    col = worst_column(rows)
    assert col == f"worst of {rp.QUICK['check']} fresh"
    for k in rp.KEYS:
        g, row = data["gain_sets"][k], rows[data["gain_sets"][k]["label"]]
        # the page's numbers are the JSON's, to the 4 digits printed
        assert number(row[col]) == pytest.approx(g["fresh"]["worst"], rel=5e-4)
        assert number(row["nominal plant"]) == pytest.approx(g["nominal_plant"], rel=5e-4)
        assert number(row["β1"]) == pytest.approx(g["values"]["beta1"], rel=1e-5)
        assert row["observer small-signal test"].split()[0] in ("pass", "fail")
    assert rows[data["gain_sets"]["paper"]["label"]]["tuning wall time (s)"] == "—"
    assert sum(int(rows[data["gain_sets"][k]["label"]]["wins of 8"]) for k in rp.KEYS) == 8
    v = data["verdict"]
    line = next(ln for ln in text.splitlines() if ln.startswith("**Verdict:**"))
    word = "met" if v["met"] else "not met"
    assert line.endswith(f"**{word}**.")
    assert v["met"] == (v["robust_worst"] < v["nominal_worst"])
    png = out / "robust.png"
    assert png.stat().st_size > 20_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "(robust.png)" in text


def test_quick_json_holds_every_number_and_they_agree(quick):
    _, _, data = quick
    n, V = rp.QUICK["check"], rp.QUICK["samples"]
    assert (data["check_variations"], data["variations"]) == (n, V)
    assert data["settings"]["iterations"] == rp.QUICK["iterations"]
    gs = data["gain_sets"]
    for g in gs.values():
        fresh = np.array(g["fresh_scores"])
        assert fresh.size == n and len(g["tuning_scores"]) == V
        assert np.all(np.isfinite(fresh)) and np.all(fresh > 0)
        assert g["fresh"]["worst"] == max(fresh)
        assert g["fresh"]["median"] == pytest.approx(float(np.median(fresh)))
        assert g["fresh"]["best"] <= g["fresh"]["p90"] <= g["fresh"]["worst"]
    # what each tuning scored its gains is what the check measures on the same plants:
    # the nominal tuning on the nominal plant, the robust one the worst tuning variation
    assert gs["nominal"]["tuning_fitness"] == pytest.approx(gs["nominal"]["nominal_plant"], 1e-12)
    assert gs["robust"]["tuning_fitness"] == pytest.approx(gs["robust"]["tuning_worst"], 1e-12)
    assert gs["paper"]["tuning_fitness"] is None and gs["paper"]["wall_s"] is None
    # the paper's gains are the scenario file's
    sc = scenario.load(rp.DEFAULT_SCENARIO)
    assert gs["paper"]["values"]["beta1"] == sc.candidate(sc.pso_tune).controller.beta1
    v = data["verdict"]
    assert v["nominal_worst"] == gs["nominal"]["fresh"]["worst"]
    assert v["robust_worst"] == gs["robust"]["fresh"]["worst"]
    better = np.array(gs["robust"]["fresh_scores"]) < np.array(gs["nominal"]["fresh_scores"])
    assert v["robust_better_on"] == int(better.sum())
    assert sum(g["wins"] for g in gs.values()) == n
    w = data["worst_variation"]["index"]
    assert gs["nominal"]["fresh_scores"][w] == gs["nominal"]["fresh"]["worst"]


def test_quick_page_shows_the_spread_in_degrees(quick):
    _, text, data = quick
    sc = scenario.load(rp.DEFAULT_SCENARIO)
    fields = [f for e in sc.spread.entries for f in e.fields]
    assert [r["field"] for r in data["spread"]["rows"]] == fields
    spread = text.split("## The spread", 1)[1].split("\n## ", 1)[0]
    for f in fields:
        assert f"| {f} |" in spread
    assert "| ripple_phase |" in spread and "0 … 360°" in spread
    # 1 arcsec of encoder noise at most, shown in degrees
    noise = next(r for r in data["spread"]["rows"] if r["field"] == "encoder_noise")
    assert noise["high"] == pytest.approx(1 / 3600, rel=1e-3) and noise["unit"] == "°"


def test_shown_puts_angles_in_degrees():
    si = scenario.load("S4").plant.replace(model_units="si")
    paper = scenario.load("S4").plant
    value, unit = rp.shown("ripple_phase", math.pi, paper)
    assert value == pytest.approx(180.0) and unit == "°"
    assert rp.shown("encoder_noise", math.radians(2.0), paper)[0] == pytest.approx(2.0)
    # omega_s is in the model's angle unit per second: deg/s in paper units already
    assert rp.shown("omega_s", 0.06, paper) == (pytest.approx(0.06), "°/s")
    assert rp.shown("omega_s", 1.0, si)[0] == pytest.approx(math.degrees(1.0))
    assert rp.shown("J", 0.2, paper) == (0.2, "kg·m²")


def test_verdict_and_wins_follow_the_scores():
    def gs(key, fresh):
        return rp.GainSet(key, key, None, None, None, fresh=np.array(fresh))

    sets = [gs("nominal", [1.0, 5.0, 2.0]), gs("robust", [2.0, 3.0, 1.5]), gs("paper", [0.5, 9, 9])]
    v = rp.verdict({g.key: g for g in sets})
    assert v["met"] and v["robust_worst"] == pytest.approx(3.0 * 180 / math.pi)
    assert v["robust_better_on"] == 2 and v["change"] == pytest.approx(3.0 / 5.0 - 1.0)
    assert rp.wins(sets) == {"nominal": 0, "robust": 2, "paper": 1}
    sets[1].fresh = np.array([2.0, 6.0, 1.5])
    v = rp.verdict({g.key: g for g in sets})
    assert not v["met"]
    assert rp.verdict_line(v).endswith("**not met**.")


def test_notes_name_a_tuned_gain_on_its_bound():
    data = {
        "variations": 16,
        "settings": {"parameters": ["beta1", "beta3"], "lower": [1.0, 1.0], "upper": [200.0, 2e4]},
        "gain_sets": {
            "nominal": {"values": {"beta1": 1.1, "beta3": 9000.0}, "wall_s": 2.0},
            "robust": {"values": {"beta1": 100.0, "beta3": 19998.2}, "wall_s": 7.0},
        },
    }
    assert rp.at_bounds(data) == [
        "β1 of the nominal tuning at its lower bound 1",
        "β3 of the robust tuning at its upper bound 20000",
    ]
    text = rp.notes(data)
    assert text.startswith("The robust tuning took 3.5× the nominal tuning's wall time")
    data["gain_sets"]["robust"]["values"]["beta3"] = 19000.0
    data["gain_sets"]["nominal"]["values"]["beta1"] = 2.0
    assert rp.at_bounds(data) == [] and "bound" not in rp.notes(data)


def test_a_scenario_without_a_spread_fails_in_one_line_writing_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert rp.main(["--out", str(out), "--scenario", "S4", "--quick", "--no-progress"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"{rp.PROG}: ")
    assert "[spread]" in err[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_the_committed_page_meets_the_goal():
    md = COMMITTED / "ROBUST.md"
    if not md.exists():
        pytest.skip("docs/report/ROBUST.md not generated yet")
    text = md.read_text(encoding="utf-8")
    data = json.loads((COMMITTED / "robust.json").read_text(encoding="utf-8"))
    assert "QUICK MODE" not in text and not data["quick"]
    assert data["variations"] >= 16 and data["check_variations"] == 64
    rows = table(text)
    col = worst_column(rows)
    assert col == "worst of 64 fresh"
    worst = {k: number(rows[data["gain_sets"][k]["label"]][col]) for k in rp.KEYS}
    assert worst["robust"] < worst["nominal"]
    for k in rp.KEYS:
        assert worst[k] == pytest.approx(data["gain_sets"][k]["fresh"]["worst"], rel=5e-4)
    line = next(ln for ln in text.splitlines() if ln.startswith("**Verdict:**"))
    assert re.search(r"\*\*met\*\*\.$", line)
    assert (COMMITTED / "robust.png").stat().st_size > 20_000
