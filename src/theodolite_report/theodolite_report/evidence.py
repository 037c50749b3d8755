"""Every claim of the table measured on the runs there are, and judged."""

from __future__ import annotations

from . import s4_evidence, sweep_evidence
from .claims import CLAIMS, Claim, Study, evaluate


def assess(study: Study) -> list[Claim]:
    """The claims whose scenario ran, in table order."""
    out = []
    for row in CLAIMS:
        source = s4_evidence if row.scenario == "S4" else sweep_evidence
        measured = source.measure(study, row)
        if measured is not None:
            out.append(evaluate(row, measured))
    return out
