"""The README's summary is built from the verdicts, not typed."""

from __future__ import annotations

from theodolite_report.claims import Claim
from theodolite_report.writer import summary


def _claim(cid, verdict, values=None):
    return Claim(cid, cid[:2], f"claim {cid}", "", "", "", verdict, values=values or {})


def test_the_summary_groups_the_claims_by_their_verdicts():
    text = summary(
        [
            _claim("S1-4", "reproduced"),
            _claim("S4-6", "reproduced with slide friction only"),
            _claim("S1-1", "partly"),
            _claim("S4-3", "not reproduced: both tests fail"),
        ]
    )
    assert text.startswith("In short, of 4 claims: reproduced (1): S1-4 claim S1-4.")
    assert "reproduced with one friction model only (1): S4-6" in text
    assert "partly (1): S1-1" in text
    assert "not reproduced (1): S4-3" in text


def test_the_summary_says_how_far_the_missed_times_are_from_ours():
    # S1-2's row holds the paper's 28 s
    text = summary([_claim("S1-2", "not reproduced", {"stick": 2.8, "slide": 1.4})])
    assert "(S1-2) are 10–20× ours" in text
    assert "× ours" not in summary([_claim("S1-2", "reproduced", {"stick": 28.0})])
