# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The recorder's count of messages lost before it, from publication sequence numbers."""

from hyperarm_control.records.sequence_gaps import SequenceGaps


def test_gaps_in_a_single_writers_sequence_are_lost_messages():
    books = SequenceGaps()
    books.writers('/a', 1)
    for sequence in (1, 2, 3, 7, 8, 10):
        books.received('/a', sequence)
    assert books.gaps == {'/a': 4} and books.total == 4


def test_a_topic_with_two_writers_is_not_counted_and_unnumbered_messages_are_ignored():
    books = SequenceGaps()
    for sequence in (1, 5):
        books.received('/b', sequence)
    books.writers('/b', 2)  # the numbers of two writers interleave
    books.received('/b', 9)
    books.received('/c', 0)
    books.received('/c', 0)
    assert books.gaps == {} and books.total == 0
