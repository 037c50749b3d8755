"""The confirmed level of a row's restarts, and the misfit around its best point."""

from __future__ import annotations

import dataclasses

from theodolite_report import paper_confirm as confirm
from theodolite_report import paper_plant as pp

#: R1's 25 restarts in the committed study (docs/report/paper_readings.json): one found
#: 0.656, and 0.689, 0.700, 0.720 are three within 5 % of the lowest of them
R1 = [0.6891, 0.7267, 0.7406, 0.7271, 0.7787, 0.7488, 0.7909, 0.6562, 0.7900, 0.7369,
      0.7001, 0.7895, 0.7560, 0.7204, 0.7258, 0.7780, 0.7544, 0.7422, 0.7912, 0.7452,
      0.7930, 0.7423, 0.7703, 0.7812, 0.7862]  # fmt: skip


def test_the_confirmed_level_is_the_lowest_three_restarts_reach_within_5_percent():
    assert pp.agreeing(R1) == 1
    assert confirm.confirmed_level(R1) == 0.6891
    # without the 0.720 the next three up agree: 0.700, 0.7258, 0.7267 (0.735 the edge)
    assert confirm.confirmed_level([m for m in R1 if m != 0.7204]) == 0.7001
    assert confirm.confirmed_level([1.0, 1.02, 1.049]) == 1.0  # a confirmed optimum
    assert confirm.confirmed_level([1.0, 1.02, 1.06]) is None
    assert confirm.confirmed_level([1.0, 1.0]) is None


def _fit():
    return pp.fit("si", "stick", popsize=2, maxiter=1, restarts=1, quick=True)


def test_the_neighbourhood_is_seeded_and_a_lone_best_shows_as_narrow():
    fit = _fit()
    around = confirm.neighbourhood(fit, quick=True)
    assert [r for r, *_ in around] == list(confirm.RADII)
    assert all(low <= median for _, median, low in around)
    assert confirm.neighbourhood(fit, quick=True) == around
    near = dataclasses.replace(fit, around=around)
    # a best point far below what surrounds it is in a narrow well; one at the median is not
    lone = dataclasses.replace(near, misfit=0.5 * around[0][1], restarts=[0.5 * around[0][1]] * 3)
    assert confirm.narrow(lone)
    assert not confirm.narrow(dataclasses.replace(near, misfit=around[0][1]))
    text = confirm.agreement(dataclasses.replace(lone, restarts=[lone.misfit, 1.0, 1.01, 1.02]))
    assert text.startswith("unconfirmed (1 of 4 within 5 %")
    assert "3 agree on 1.000" in text and "narrow well" in text
