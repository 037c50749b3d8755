"""The reproduction command end to end, shortened (``--quick``), and the committed report."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from theodolite_report import reproduce

ROOT = Path(__file__).resolve().parents[3]
#: not in scripts/test.sh --quick (../../../conftest.py): the quick report takes 13 s
SLOW = {
    "test_quick_report_lists_every_claim_with_a_verdict",
    "test_quick_report_figures_exist_and_cover_every_variant",
    "test_quick_report_results_json",
    "test_quick_report_has_the_loop_margins_of_s1_and_s2",
}
CLAIM_IDS = (
    [f"S1-{i}" for i in range(1, 5)]
    + [f"S2-{i}" for i in range(1, 7)]
    + [f"S3-{i}" for i in range(1, 5)]
    + [f"S4-{i}" for i in range(1, 11)]
)
VERDICT = re.compile(
    r"\*\*(reproduced|partly|not reproduced[^*]*|reproduced with \w+ "
    r"friction only)\*\*"
)


def _claim_rows(text: str) -> dict[str, str]:
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.split("|")]
        if len(cells) > 2 and cells[1] in CLAIM_IDS:
            rows[cells[1]] = line
    return rows


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    assert reproduce.main(["--out", str(out), "--quick", "--no-progress"]) == 0
    return out


def test_quick_report_lists_every_claim_with_a_verdict(quick_report):
    text = (quick_report / "README.md").read_text(encoding="utf-8")
    assert "QUICK MODE" in text
    rows = _claim_rows(text)
    assert sorted(rows) == sorted(CLAIM_IDS)
    for cid, line in rows.items():
        assert VERDICT.search(line), f"{cid} has no verdict: {line}"
        assert "{" not in line and "}" not in line, f"{cid} has an unfilled field: {line}"


def test_quick_report_figures_exist_and_cover_every_variant(quick_report):
    text = (quick_report / "README.md").read_text(encoding="utf-8")
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text)
    for name in figures:
        assert (quick_report / name).stat().st_size > 1000, name
    for s in ("S1", "S2", "S3"):
        for units in ("paper", "si"):
            for friction in ("stick", "slide"):
                assert f"{s}_{units}_{friction}.png" in figures
    assert {"S4_fig9_pso.png", "S4_long.png", "S4_fig10_paper_stick.png"} <= set(figures)
    assert "Table 2 of the paper beside ours" in text
    assert "31.2358" in text  # the paper's tuned gains and their stability test
    # the PSO scores what the tuner scores: the encoder angle (model.md), not the truth
    assert "fitness ITAE of the encoder angle y" in text and "ITAE of the true" not in text
    assert "In short" not in text  # a quick run gets no canned conclusions


def test_quick_report_results_json(quick_report):
    data = json.loads((quick_report / "results.json").read_text(encoding="utf-8"))
    assert set(data["sweeps"]) == {"S1", "S2", "S3"}
    # 3 scenarios x 2 units x 2 frictions x 2 limits, 3 + 5 + 5 candidates
    assert len(data["sweeps"]["S2"]) == 2 * 2 * 2 * 5
    assert set(data["s4"]) == {"paper/stick", "paper/slide", "si/stick", "si/slide"}
    assert len(data["s4"]["paper/stick"]["pso_history"]) == reproduce.QUICK.pso_iterations


def test_the_committed_report_is_a_full_run_covering_every_claim():
    report = ROOT / "docs" / "report" / "README.md"
    if not report.exists():
        pytest.skip("docs/report not generated yet")
    text = report.read_text(encoding="utf-8")
    assert "QUICK MODE" not in text
    assert "ITAE of the true" not in text
    assert sorted(_claim_rows(text)) == sorted(CLAIM_IDS)
    for name in re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text):
        assert (report.parent / name).is_file(), name


def test_quick_report_has_the_loop_margins_of_s1_and_s2(quick_report):
    text = (quick_report / "README.md").read_text(encoding="utf-8")
    section = text.split("## Loop margins of S1's and S2's gain sets", 1)[1].split("\n## ", 1)[0]
    rows = [r for r in section.splitlines() if r.startswith("| S1 ") or r.startswith("| S2 ")]
    assert len(rows) == 2 * (3 + 5)  # S1's three, S2's five gain sets, delay 0 and 1
    assert "small-signal linearisation" in section
    # a sample of delay costs phase: the margin falls for every gain set
    pm = {}
    for r in rows:
        cells = [c.strip() for c in r.split("|")]
        pm[(cells[1], cells[2], cells[3])] = float(cells[5])
        assert cells[9] == "stable"
    for (s, label, delay), value in pm.items():
        if delay == "1":
            assert value < pm[(s, label, "0")]
