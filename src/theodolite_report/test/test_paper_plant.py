"""The fit of the plant family to the paper's numbers: targets taken from the claim
rows, the misfit, a fit never worse than Table 1's plant, and a page whose verdicts
follow from the numbers."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from theodolite_report import paper_plant as pp
from theodolite_report import paper_plant_page as page
from theodolite_report import paper_readings as pr
from theodolite_report.claims import CLAIMS

#: not in scripts/test.sh --quick (../../../conftest.py): four command runs, 12 s
SLOW = {"test_the_readings_page_has_the_rows_it_ran_and_adds_later_ones"}


def test_targets_are_the_claim_rows_numbers():
    tg = pp.targets()
    rows = {r.id: r for r in CLAIMS}
    assert len(tg) == 24
    for t in tg:
        paper = rows[t.row].paper
        assert t.paper in (paper if isinstance(paper, tuple) else (paper,))
    # Table 2 (S3-1, S3-2, S3-4) in full, the tracking errors (S3-3) left out
    assert [t.paper for t in tg if t.row == "S3-1"] == list(rows["S3-1"].paper)
    assert not any(t.row == "S3-3" for t in tg)


def test_misfit_is_the_log_ratio_capped_for_a_target_never_reached():
    t = pp.targets()[0]
    assert t.misfit(t.paper) == 0.0
    assert t.misfit(2 * t.paper) == pytest.approx(math.log(2.0))
    assert t.misfit(t.paper / 2) == pytest.approx(math.log(2.0))
    assert t.misfit(math.nan) == pp.MISS and t.misfit(0.0) == pp.MISS
    assert t.misfit(1e6 * t.paper) == pp.MISS


def test_table1_point_is_the_default_plant():
    ev = pp.Evaluator(pp.targets(), "paper", "stick", quick=True)
    a, b = ev.measure(pp.plant_values(pp.table1_point())), ev.measure({})
    assert [x for x in a if x == x] == [x for x in b if x == x]  # NaN: never converged
    assert [x != x for x in a] == [x != x for x in b]


def test_a_fit_is_never_worse_than_table1_and_its_page_follows_its_numbers():
    fit = pp.fit("paper", "stick", popsize=2, maxiter=1, quick=True)
    assert fit.misfit <= fit.table1_misfit + 1e-12
    assert len(fit.ours) == len(fit.table1) == len(pp.targets())
    # a plant that hits every number: every claim reproduced, and the page says so
    perfect = dataclasses.replace(fit, ours=[t.paper for t in pp.targets()], misfit=0.0)
    assert all(page.hits(perfect))
    assert page.claims_reproduced(perfect) == list(dict.fromkeys(t.row for t in pp.targets()))
    text = page.page([fit, perfect], {"seed": 1, "popsize": 2, "maxiter": 1})
    assert "Every target is reproduced." in text
    assert "## The best fit: paper units, stick friction" in text
    off = dataclasses.replace(perfect, ours=[1.2 * t.paper for t in pp.targets()])
    assert not page.hits(off)[0]  # 20 % off a 15 % claim


def test_a_batch_of_plants_measures_as_each_plant_alone():
    ev = pp.Evaluator(pp.targets(), "si", "stick", quick=True)
    x = pp.table1_point("si")
    plants = [
        pp.plant_values(x * f) for f in ([1.0, 1.0, 1.0, 1.0, 1.0], [0.6, 1.4, 0.7, 1.2, 2.0])
    ]
    alone = [ev.measure(p) for p in plants]
    together = ev.measure_many(plants, chunk=2)
    for a, b in zip(alone, together, strict=True):
        assert [v == w or (v != v and w != w) for v, w in zip(a, b, strict=True)] == [True] * len(a)
    assert alone[0] != alone[1]  # the two plants differ, so a mixed-up row would show


def test_restarts_each_search_and_the_best_is_kept():
    fit = pp.fit("si", "stick", popsize=2, maxiter=1, restarts=3, quick=True)
    assert len(fit.restarts) == 3
    assert fit.misfit == min(fit.restarts)
    assert fit.misfit <= fit.table1_misfit + 1e-12  # the first restart holds Table 1's plant
    # agreement: three within 5 % of the lowest confirm, a spread of 6 % or fewer than
    # three do not, and a restart stuck elsewhere does not undo three that agree
    assert dataclasses.replace(fit, restarts=[1.0, 1.02, 1.049]).confirmed
    assert not dataclasses.replace(fit, restarts=[1.0, 1.02, 1.06]).confirmed
    assert not dataclasses.replace(fit, restarts=[1.0, 1.0]).confirmed
    assert dataclasses.replace(fit, restarts=[1.3, 1.0, 1.04, 2.0, 1.01]).confirmed
    assert pp.agreeing([1.3, 1.0, 1.04, 2.0, 1.01]) == 3
    assert "unconfirmed" in page._agreement(dataclasses.replace(fit, restarts=[1.0, 2.0, 1.0]))
    assert "confirmed (3 of 4 within 5 %" in page._agreement(
        dataclasses.replace(fit, restarts=[1.0, 2.0, 1.01, 1.02])
    )


def test_restarts_go_on_until_three_agree_and_a_fit_resumes_where_it_stopped():
    small = {"popsize": 2, "maxiter": 1, "quick": True}
    two = pp.fit("si", "stick", restarts=2, **small)
    more = pp.fit("si", "stick", restarts=2, max_restarts=5, **small)
    n = len(more.restarts)
    assert more.restarts[:2] == two.restarts and 3 <= n <= 5
    # it stopped at the first count where three agreed, or at the cap
    assert all(pp.agreeing(more.restarts[:k]) < 3 for k in range(3, n))
    assert more.confirmed or n == 5
    # resuming the two-restart fit gives the fit the restarts at once give
    resumed = pp.fit("si", "stick", restarts=2, max_restarts=5, resume=two, **small)
    assert resumed.restarts == more.restarts
    assert resumed.misfit == more.misfit and resumed.evaluations == more.evaluations
    assert resumed.wall_time > two.wall_time


def test_a_search_count_below_one_is_refused_in_one_line(tmp_path, capsys):
    assert page.main(["--out", str(tmp_path), "--restarts", "0"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--restarts must be at least 1" in err[0]
    assert list(tmp_path.iterdir()) == []


def _s2_run(limit):
    ev = pp.Evaluator(pp.targets(), "paper", "stick", quick=True, limit=limit)
    v, cands, *_rest, duration = ev.runs["S2"]
    tr = v.simulate(duration=duration, candidates=cands)
    return tr


def test_the_voltage_limit_acts_where_the_reading_puts_it():
    # S2's omega_c = 20 candidate commands ~18 V unlimited. Limited at the driver, the
    # controller's observer still takes its unlimited output for the applied voltage;
    # at the controller, the observer sees the clipped one: the motor gets at most 9 V
    # either way, and the two loops differ
    free, driver, ctrl = (_s2_run(x) for x in ("claims", "driver", "controller"))
    i = int(np.argmax([np.max(np.abs(u)) for u in free.u_cmd]))
    assert np.max(np.abs(free.u[i])) > 12.0
    assert np.max(np.abs(driver.u_cmd[i])) > 12.0
    for tr in (driver, ctrl):
        assert np.max(np.abs(tr.u[i])) <= 9.0 + 1e-9
        assert not np.allclose(tr.theta[i], free.theta[i])  # the motor saw the limit
    assert not np.allclose(driver.theta[i], ctrl.theta[i])
    with pytest.raises(ValueError, match="limit must be one of"):
        pp.Evaluator(pp.targets(), "paper", "stick", quick=True, limit="motor")


def test_a_free_h0_enters_every_candidate_and_slows_the_profile():
    ev = pp.Evaluator(pp.targets(), "paper", "stick", quick=True, free_h0=True)
    assert [p[0] for p in ev.parameters][-1] == "h0"
    x = pp.table1_point("paper", ev.parameters)
    assert x[-1] == 0.001  # model.md's h0 = T
    same, slow = pp.plant_values(x), pp.plant_values(np.append(x[:-1], 0.05))
    a, b = ev.measure(same), ev.measure(slow)
    # h0 = T is model.md's: the same numbers as without h0 free
    plain = pp.Evaluator(pp.targets(), "paper", "stick", quick=True).measure(
        pp.plant_values(x[:-1])
    )
    assert [v == w or (v != v and w != w) for v, w in zip(a, plain, strict=True)] == [True] * len(a)
    assert a != b
    tg = pp.targets()
    k = next(j for j, t in enumerate(tg) if t.row == "S3-1")  # Table 2's max velocity, r = 0.2
    assert b[k] < a[k]  # fhan with h0 > T holds the TD's velocity lower


def test_the_readings_page_has_the_rows_it_ran_and_adds_later_ones(tmp_path):
    # two fitted rows (every row costs a fit: the full table is the study's, not a
    # test's), then one more added by a later --only
    argv = ["--out", str(tmp_path), "--readings", "--quick", "--popsize", "1", "--maxiter", "1",
            "--restarts", "1", "--only", "R1,R4 driver"]  # fmt: skip
    assert page.main(argv) == 0
    md = (tmp_path / "PAPER_READINGS.md").read_text()
    for rid in ("R1", "R4 driver"):
        assert f"| {rid} |" in md, rid
    assert "| R2 |" not in md and "not run" not in md
    assert "unconfirmed (1 restart, 3 needed)" in md
    assert "| S2-3 |" in md and "smoke test, not a result" in md
    assert "closest reading: mean misfit of the claim's targets" in md
    fit = pp.Fit("paper", "stick", {}, 0.0, 0.0, [t.paper for t in pp.targets()], [], 0, 0.0)
    assert pr.claim_misfit(fit, "S2-3") == 0.0  # the paper's own numbers
    off = dataclasses.replace(fit, ours=[2.0 * t.paper for t in pp.targets()])
    assert abs(pr.claim_misfit(off, "S2-3") - math.log(2.0)) < 1e-12
    data = json.loads((tmp_path / "paper_readings.json").read_text())
    assert [r["id"] for r in data["readings"]] == ["R1", "R4 driver"]
    assert data["readings"][0]["fit"]["continuous_time"] is True
    assert data["readings"][1]["fit"]["limit"] == "driver"
    assert [len(a) for a in data["readings"][0]["fit"]["around"]] == [3, 3]
    assert "Confirmed best misfit of each reading" in md and "R1 none (its best" in md
    # a later --only adds its rows to the folder's study and keeps the others as they were
    assert page.main(argv[:-1] + ["R3"]) == 0
    again = json.loads((tmp_path / "paper_readings.json").read_text())
    assert [r["id"] for r in again["readings"]] == ["R1", "R3", "R4 driver"]
    assert again["readings"][0] == data["readings"][0]
    assert again["readings"][1]["fit"]["eso_substeps"] == 40
    assert "| R3 |" in (tmp_path / "PAPER_READINGS.md").read_text()
    # --resume goes on with a row's restarts: its first stays, one more is added
    assert page.main(argv[:-1] + ["R3", "--resume", "--max-restarts", "2"]) == 0
    on = json.loads((tmp_path / "paper_readings.json").read_text())["readings"]
    assert on[1]["fit"]["restarts"][:1] == again["readings"][1]["fit"]["restarts"]
    assert len(on[1]["fit"]["restarts"]) == 2 and on[0] == data["readings"][0]
    # other search settings: the earlier rows are not this study's, none is kept
    assert page.main(argv[:-1] + ["R3", "--seed", "2"]) == 0
    fresh = json.loads((tmp_path / "paper_readings.json").read_text())
    assert [r["id"] for r in fresh["readings"]] == ["R3"]


def test_an_unknown_reading_is_refused_in_one_line(tmp_path, capsys):
    assert page.main(["--out", str(tmp_path), "--readings", "--only", "R9"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown reading R9" in err[0]
    assert list(tmp_path.iterdir()) == []
    # nothing to resume from, or no rows named: refused the same way
    for extra, says in ((["--only", "R1"], "has no fit of R1"), ([], "give --readings --only")):
        assert page.main(["--out", str(tmp_path), "--readings", "--resume", *extra]) != 0
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
    assert list(tmp_path.iterdir()) == []
    assert {r.id for r in pr.pick(None)} >= {
        "R0",
        "R1",
        "R2",
        "R3",
        "R4 driver",
        "R5 ke",
        "R5 ke+kT",
    }


def test_a_motor_constant_reading_scales_it_in_every_scenario_and_only_it():
    scale = {"ke": math.pi / 180.0}
    plain = pp.Evaluator(pp.targets(), "paper", "stick", quick=True)
    ev = pp.Evaluator(pp.targets(), "paper", "stick", quick=True, motor_scale=scale)
    for name, (v, *_rest) in ev.runs.items():
        base = plain.runs[name][0].plant
        assert v.plant.ke == pytest.approx(base.ke * math.pi / 180.0), name
        assert v.plant.replace(ke=base.ke) == base, name
    values = pp.plant_values(pp.table1_point("paper", ev.parameters))
    # less back-EMF damping: the same plant reaches the targets at other values
    assert ev.measure(values) != plain.measure(values)
