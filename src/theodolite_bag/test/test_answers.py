"""Pairing each sample with the answer to it by receive time, bursts included."""

from __future__ import annotations

import numpy as np

from theodolite_bag.episodes import answer_positions


def test_a_burst_of_samples_takes_its_answers_in_order():
    # samples 0..5 at 1 ms; sample 2 arrived 3 ms late, so 2, 3, 4 share its receive
    # time and their answers (logged just after it, in order) do too
    log = np.array([1.0, 2.0, 5.0, 5.0, 5.0, 6.0])
    answers = np.array([1.1, 2.1, 5.1, 5.1, 5.1, 6.1])
    assert answer_positions(answers, log).tolist() == [0, 1, 2, 3, 4, 5]


def test_a_lost_answer_does_not_shift_the_others():
    # the answer to sample 1 never arrived: sample 1 takes sample 2's, and from sample
    # 2 on every sample has its own again (only a burst is paired by order)
    log = np.array([1.0, 2.0, 3.0, 4.0])
    answers = np.array([1.1, 3.1, 4.1])
    assert answer_positions(answers, log).tolist() == [0, 1, 1, 2]


def test_the_last_samples_of_a_burst_without_answers_point_past_the_end():
    log = np.array([1.0, 2.0, 2.0, 2.0])
    answers = np.array([1.1, 2.1])
    pos = answer_positions(answers, log)
    assert pos.tolist() == [0, 1, 2, 3] and (pos >= len(answers)).sum() == 2
