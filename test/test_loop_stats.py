# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The loop's latency books: percentiles against numpy's, lost and late answers."""

import math

from hyperarm_sim.loop.loop_stats import (ANSWER_WINDOW, BIN_NS, BINS, LoopStats,
                                          lost_between_answers)
import numpy as np


def test_percentiles_match_numpy_to_half_a_bin():
    rng = np.random.default_rng(3)
    latencies = np.concatenate([rng.gamma(4.0, 100_000.0, 20_000),  # about 0.4 ms
                                rng.uniform(1e6, 2e7, 300)]).astype(np.int64)
    stats = LoopStats()
    for k, latency in enumerate(latencies):
        stats.published(k, 1_000 * k)
        assert stats.answered(k, 1_000 * k + int(latency))
    quantiles = (1, 50, 90, 99, 99.9)
    expected = np.percentile(latencies, quantiles, method='nearest') * 1e-6
    np.testing.assert_allclose(stats.percentiles_ms(*quantiles), expected,
                               atol=0.5 * BIN_NS * 1e-6 + 1e-9)
    assert stats.max_ms() == latencies.max() * 1e-6
    assert stats.answered_count == latencies.size and stats.lost == 0


def test_latencies_beyond_the_histogram_report_the_maximum():
    stats = LoopStats()
    beyond = 3 * BINS * BIN_NS
    for k in range(10):
        stats.published(k, 0)
        stats.answered(k, beyond + k)
    assert stats.percentiles_ms(50) == [(beyond + 9) * 1e-6]


def test_unanswered_states_are_lost_when_a_later_one_is_answered_and_late_answers_counted():
    stats = LoopStats()
    assert all(math.isnan(v) for v in stats.percentiles_ms(50, 99))
    stats.published(0, 0)
    stats.answered(0, 300_000)
    for k in range(1, ANSWER_WINDOW + 11):
        stats.published(k, k)  # not answered
    assert stats.lost == 0  # the controller may have stopped: nothing later was answered
    stats.published(100, 100)
    stats.answered(100, 400_000)
    assert stats.lost == ANSWER_WINDOW + 10
    assert not stats.answered(1, 10**9)  # its state was already counted lost
    assert stats.late == 1 and stats.answered_count == 2


def test_states_before_the_loop_closes_are_not_lost():
    stats = LoopStats()
    for k in range(18):  # discovery: the controller does not see these yet
        stats.published(k, k)
    stats.published(18, 18)
    stats.answered(18, 300)
    stats.published(19, 19)
    stats.answered(19, 400)
    assert stats.lost == 0 and stats.answered_count == 2


def test_the_live_books_and_the_recorded_run_count_the_same_lost_commands():
    rng = np.random.default_rng(7)
    for trial in range(30):
        answered = rng.random(3000) < rng.choice([0.5, 0.95, 0.999])
        answered[:rng.integers(0, 40)] = False  # a start before the loop closes
        if trial % 3 == 0:
            answered[-rng.integers(1, 200):] = False  # a controller that stopped
        stats = LoopStats()
        for k, yes in enumerate(answered):
            stats.published(k, k)
            if yes:
                stats.answered(k, k + 1)
        assert stats.lost == lost_between_answers(answered), trial
        assert stats.answered_count == answered.sum()
    assert lost_between_answers(np.zeros(5, bool)) == 0
    assert lost_between_answers(np.array([0, 1, 0, 0, 1, 0], bool)) == 2


def test_offers_before_a_start_on_the_first_answer_are_not_lost_even_answered_late():
    stats = LoopStats()
    for k in range(30):  # the initial state offered every period
        stats.published(k, k)
    stats.answered(3, 100)  # the first answer starts the run: the simulator closes the loop
    stats.loop_closed()
    stats.published(30, 30)  # the run's first state
    stats.answered(25, 200)  # an offer still in flight; the controller skipped 4 to 24
    stats.answered(30, 300)
    assert stats.lost == 0 and stats.answered_count == 1  # the offers' answers do not count
    assert stats.percentiles_ms(50) == [0.5 * BIN_NS * 1e-6]  # state 30's 270 ns alone
    for k in range(31, 34):
        stats.published(k, k)
    stats.answered(33, 400)  # now a state of the run goes unanswered: lost
    assert stats.lost == 2
