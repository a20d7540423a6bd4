# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Checks of a recorded lockstep bag with the independent readers, rosbags and mcap."""

from pathlib import Path

from mcap.reader import make_reader
from rosbags.highlevel import AnyReader


def recorder_record(bag: Path) -> dict[str, str]:
    """Return the ``hyperarm/recorder`` metadata record of a bag, read with mcap's reader."""
    with next(bag.glob('*.mcap')).open('rb') as stream:
        return next(m.metadata for m in make_reader(stream).iter_metadata()
                    if m.name == 'hyperarm/recorder')


def assert_every_state_once(bag: Path, ticks: int) -> None:
    """Each of ``ticks`` lockstep states once, stamps k control periods, by rosbags and mcap."""
    with AnyReader([bag]) as reader:
        state = [c for c in reader.connections if c.topic == '/hyperarm/state']
        stamps = [(m := reader.deserialize(raw, con.msgtype)).header.stamp.sec * 10**9
                  + m.header.stamp.nanosec for con, _, raw in reader.messages(state)]
    assert stamps == [k * 1_000_000 for k in range(ticks)]  # 1 ms control period
    with next(bag.glob('*.mcap')).open('rb') as stream:
        reader = make_reader(stream)
        counts = reader.get_summary().statistics.channel_message_counts
        channels = reader.get_summary().channels
    per_topic = {channels[i].topic: n for i, n in counts.items()}
    assert per_topic['/hyperarm/state'] == per_topic['/hyperarm/tendon_moment'] == ticks
    record = recorder_record(bag)
    assert record['count:/hyperarm/state'] == str(ticks)
    assert record.get('gaps:/hyperarm/state', '0') == '0'
