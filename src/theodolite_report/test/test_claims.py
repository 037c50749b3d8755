"""The verdict logic of the claim table: every comparison can pass and can fail."""

from __future__ import annotations

import math

import pytest

from theodolite_report.claims import CLAIMS, KINDS, M, Row, close, judge, rank, trend, verdict

NAN = math.nan


def test_close_counts_the_tolerance_relative_to_the_paper():
    assert close(1.15, 1.0)
    assert close(0.86, 1.0)
    assert not close(1.16, 1.0)
    assert close(-1.05, -1.0, tol=0.1)
    assert not close(1.3, 1.0, tol=0.2)


def test_close_never_holds_for_a_run_that_did_not_converge():
    assert not close(NAN, 1.0)
    assert not close(math.inf, 1.0, tol=10.0)


@pytest.mark.parametrize(
    ("values", "decreasing", "expected"),
    [
        ([3.0, 2.0, 1.0], True, "monotone"),
        ([3.0, 3.0, 1.0], True, "monotone"),  # a tie is no reversal
        ([3.0, 4.0, 1.0], True, "overall"),
        ([1.0, 2.0, 3.0], True, "no"),
        ([1.0, 1.0, 1.0], True, "no"),  # flat claims nothing
        ([1.0, 2.0, 3.0], False, "monotone"),
        ([3.0, 2.0, 1.0], False, "no"),
        ([NAN, NAN, 1.0], True, "monotone"),  # never converged ranks as slowest
        ([NAN, 2.0, NAN], True, "no"),
        ([NAN, NAN, NAN], True, "no"),
    ],
)
def test_trend(values, decreasing, expected):
    assert trend(values, decreasing) == expected


def test_verdict_needs_both_friction_models_for_reproduced():
    assert verdict({"stick": True, "slide": True}) == "reproduced"
    assert verdict({"stick": False, "slide": True}) == "reproduced with slide friction only"
    assert verdict({"stick": True}) == "reproduced with stick friction only"


def test_verdict_falls_back_to_partly_then_not_reproduced():
    assert verdict({"stick": False, "slide": False}, {"slide": True}) == "partly"
    assert verdict({"stick": False, "slide": False}, {"stick": False}) == "not reproduced"
    assert verdict({"stick": False, "slide": False}) == "not reproduced"


def _row(kind, paper=None, **kw):
    return Row("S9-1", "a claim", M("x"), paper, "s", kind, **kw)


def test_approx_with_a_looser_partial_tolerance():
    row = _row("≈", 1.0, partial_tol=2.0)
    assert judge(row, {"stick": 1.1, "slide": 0.9}) == "reproduced"
    assert judge(row, {"stick": 2.9, "slide": 1.1}) == "reproduced with slide friction only"
    assert judge(row, {"stick": 2.9, "slide": 2.9}) == "partly"
    assert judge(row, {"stick": 3.1, "slide": NAN}) == "not reproduced"


def test_a_trend_claim_is_partly_when_only_the_ends_agree():
    row = _row("falls")
    assert judge(row, {"stick": [3, 2, 1], "slide": [3, 2, 1]}) == "reproduced"
    assert judge(row, {"stick": [3, 4, 1], "slide": [3, 4, 1]}) == "partly"
    assert judge(row, {"stick": [1, 2, 3], "slide": [1, 2, 3]}) == "not reproduced"


def test_each_value_and_the_trend_for_a_table_column():
    row = _row("≈ each, rises", (1.0, 2.0, 3.0))
    assert judge(row, {"stick": [1.0, 2.1, 3.1], "slide": [1.0, 2.0, 3.0]}) == "reproduced"
    assert judge(row, {"stick": [1.0, 2.5, 3.0], "slide": [1.0, 2.5, 3.0]}) == "partly"
    assert judge(row, {"stick": [3.0, 2.0, 1.0], "slide": [3.0, 2.0, 1.0]}) == "not reproduced"


def test_each_value_without_a_trend_has_no_partial_verdict():
    row = _row("≈ each", (1.0, 10.0))
    assert judge(row, {"stick": (1.0, 10.0), "slide": (1.1, 9.0)}) == "reproduced"
    assert judge(row, {"stick": (1.0, 20.0), "slide": (1.0, 20.0)}) == "not reproduced"


def test_order_kinds():
    above = _row("above")
    assert judge(above, {"stick": (2.0, 1.0), "slide": (2.0, 1.0)}) == "reproduced"
    assert judge(above, {"stick": (1.0, 2.0), "slide": (1.0, 1.0)}) == "not reproduced"
    below = _row("≈ and below", (1.0, 5.0), tol=0.5)
    assert judge(below, {"stick": (1.2, 5.0), "slide": (1.4, 2.0)}) == "reproduced"
    assert judge(below, {"stick": (0.1, 5.0), "slide": (0.1, 2.0)}) == "partly"
    assert judge(below, {"stick": (1.0, 0.5), "slide": (1.0, 0.9)}) == "not reproduced"


def test_never_holds_and_under():
    never = _row("never")
    assert judge(never, {"stick": [NAN, NAN], "slide": [NAN, NAN]}) == "reproduced"
    assert judge(never, {"stick": [1.0, NAN], "slide": [1.0, NAN]}) == "partly"
    holds = _row("holds")
    assert judge(holds, {"stick": (True, True), "slide": (True, True)}) == "reproduced"
    assert judge(holds, {"stick": (False, False), "slide": (False, False)}) == (
        "not reproduced: both tests fail"
    )
    under = _row("under", tol=0.1)
    assert judge(under, {"stick": 0.05, "slide": 0.2}) == "reproduced with stick friction only"


def test_a_ceiling_caps_a_claim_the_paper_gives_no_test_for():
    row = _row("under", tol=0.1, ceiling="partly")
    assert judge(row, {"stick": 0.05, "slide": 0.05}) == "partly"
    assert judge(row, {"stick": 0.5, "slide": 0.5}) == "not reproduced"


def test_an_unknown_kind_is_an_error_not_a_verdict():
    with pytest.raises(ValueError, match="unknown comparison kind"):
        judge(_row("about"), {"stick": 1.0, "slide": 1.0})


def test_verdict_ranks_order_best_first():
    order = ["reproduced", "reproduced with stick friction only", "partly", "not reproduced: x"]
    assert [rank(v) for v in order] == [0, 1, 2, 3]


def test_the_table_has_one_row_per_claim_with_a_known_kind():
    ids = [r.id for r in CLAIMS]
    assert len(ids) == len(set(ids))
    for row in CLAIMS:
        assert row.kind.partition(", ")[0] in KINDS, row.id
        assert (row.paper is None) == bool(row.qualitative), row.id
        if row.kind.startswith("≈") and row.paper is not None:
            assert row.tol > 0, row.id
