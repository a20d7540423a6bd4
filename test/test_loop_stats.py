# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The loop's latency books: percentiles against numpy's, lost and late answers."""

import math

from hyperarm_sim.loop.loop_stats import ANSWER_WINDOW, BIN_NS, BINS, LoopStats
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


def test_unanswered_states_are_lost_once_the_window_passes_and_late_answers_counted():
    stats = LoopStats()
    assert all(math.isnan(v) for v in stats.percentiles_ms(50, 99))
    stats.published(0, 0)
    stats.answered(0, 300_000)
    for k in range(1, ANSWER_WINDOW + 11):
        stats.published(k, k)  # never answered
    assert stats.lost == 10
    assert not stats.answered(1, 10**9)  # its state was already counted lost
    assert stats.late == 1 and stats.answered_count == 1


def test_a_state_left_unanswered_among_answered_ones_is_lost_once_the_window_passes():
    stats = LoopStats()
    stats.published(0, 0)
    stats.answered(0, 300_000)
    stats.published(1, 1)  # never answered, while every later state is
    for k in range(2, ANSWER_WINDOW + 1):
        stats.published(k, k)
        stats.answered(k, k + 300_000)
    assert stats.lost == 0  # 49 states later: still in the window
    stats.published(ANSWER_WINDOW + 1, 0)
    assert stats.lost == 1
