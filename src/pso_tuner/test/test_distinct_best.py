"""Which PSO candidates the tuner confirms live: the best, each position once."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from pso_tuner.tuner_node import distinct_best


def _run(fitness, positions):
    return SimpleNamespace(fitness=np.asarray(fitness), positions=np.asarray(positions))


def test_a_converged_swarm_yields_each_position_once_best_first():
    # 2 iterations x 3 particles, one parameter; the swarm sits on 1.0 twice
    res = _run(
        [[3.0, 1.0, 2.0], [1.0, 0.5, math.inf]],
        [[[30.0], [10.0], [20.0]], [[10.0], [5.0], [99.0]]],
    )
    picks = distinct_best(res, 3)
    assert [f for _, f in picks] == [0.5, 1.0, 2.0]
    assert [float(x[0]) for x, _ in picks] == [5.0, 10.0, 20.0]


def test_screened_out_candidates_are_never_confirmed_and_fewer_may_come_back():
    res = _run([[math.inf, 2.0], [math.inf, 2.0]], [[[1.0], [2.0]], [[3.0], [2.0]]])
    picks = distinct_best(res, 3)
    assert len(picks) == 1
    assert picks[0][1] == 2.0


def test_positions_within_the_tolerance_count_as_one():
    # a valley walk's last points differ by 1e-7 of the gain: one candidate
    res = _run([[1.0, 1.0 + 1e-12, 1.5]], [[[7.0, 2.0], [7.0 * (1 + 1e-7), 2.0], [7.01, 2.0]]])
    picks = distinct_best(res, 3)
    assert [f for _, f in picks] == [1.0, 1.5]
    assert len(distinct_best(res, 3, rtol=1e-9)) == 3
