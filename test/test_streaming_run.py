# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The analysis node's streaming core against analyse, on the same messages.

Runs are fed as serialised messages in batches of random size, as the node receives them, and
compared with ``public(analyse(...))`` of the whole decoded run: exact where the summary
keeps what the metric needs, to the stated resolution where a bounded summary stands in.
"""

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.metrics import settling_time
from hyperarm_control.law.presets import Preset
from hyperarm_control.records import streaming_run
from hyperarm_control.records.bag_reader import (COMMAND_TOPIC, decode_stamped, DIAGNOSTICS_TOPIC,
                                                 MOMENT_TOPIC, PARAMETER_EVENTS_TOPIC,
                                                 StampedSeries, STATE_TOPIC)
from hyperarm_control.records.run_analysis import (analyse, fitted_decay_rate, gravity_rows,
                                                   public, RunRecord)
from hyperarm_control.records.streaming_run import (LatencyHistogram, RatioBlocks,
                                                    records_decay_rate, records_settling_time,
                                                    StreamingAnalysis, SuffixRecords)
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

BASE_NS = 1_780_000_000_000_000_000
"""A wall-clock epoch for source and receive times [ns]."""
PERIOD = 1_000_000
CLASSES = {STATE_TOPIC: JointState, COMMAND_TOPIC: WrenchStamped, MOMENT_TOPIC: WrenchStamped}
EXTRA = ('runs', 'previous_run', 'streaming')
"""What the streaming report adds to analyse's keys."""


def stamp_of(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def stamp_ns(message: tuple, topic: str = STATE_TOPIC) -> int:
    """Return the header stamp of a (receive time, source time, bytes) message."""
    return int(decode_stamped(topic, [message], decoder(topic)).stamp_ns[0])


def decoder(topic: str):
    return lambda data: deserialize_message(data, CLASSES[topic])


def state_bytes(stamp: int, q: np.ndarray, v: np.ndarray) -> bytes:
    msg = JointState(name=[f's_{i:03d}' for i in range(q.size)], position=q.tolist(),
                     velocity=v.tolist(), effort=[0.0] * q.size)
    msg.header.stamp = stamp_of(stamp)
    return serialize_message(msg)


def wrench_bytes(stamp: int, tau: float) -> bytes:
    msg = WrenchStamped()
    msg.header.stamp = stamp_of(stamp)
    msg.wrench.torque.z = float(tau)
    return serialize_message(msg)


class Run:
    """A run's messages, as (receive time, source time, bytes) per topic and events."""

    def __init__(self) -> None:
        self.topics: dict[str, list] = {STATE_TOPIC: [], COMMAND_TOPIC: [], MOMENT_TOPIC: []}
        self.events: list[tuple[str, int, object]] = []

    def add_loop(self, rng, stamps, sent, q, v, tau, answer=True) -> None:
        """
        States, the moments applied to them and (with ``answer``) their commands.

        Each topic has one writer, whose messages DDS delivers in the order they were sent.
        """
        answered = 0
        for k, (stamp, when) in enumerate(zip(stamps, sent)):
            log = int(when + rng.integers(20_000, 300_000))
            self.topics[STATE_TOPIC].append((log, int(when), state_bytes(stamp, q[k], v[k])))
            moment = wrench_bytes(stamp, tau[k])
            self.topics[MOMENT_TOPIC].append((log + 1000, int(when), moment))
            if answer:
                answered = max(answered + 1, int(when + rng.lognormal(np.log(3e5), 0.4)))
                self.topics[COMMAND_TOPIC].append((answered + 50_000, answered,
                                                   wrench_bytes(stamp, tau[k])))

    def decoded(self, topics=None) -> dict:
        return {t: decode_stamped(t, m, decoder(t)) for t, m in self.topics.items()}

    def reference(self, values: dict) -> dict:
        """Return what analyse gives for these messages."""
        events: dict = {DIAGNOSTICS_TOPIC: [], PARAMETER_EVENTS_TOPIC: []}
        for topic, log, msg in self.events:
            events[topic].append((log, msg))
        return public(analyse(RunRecord.from_topics(dict(values), self.decoded(), events)))

    def feed(self, analysis: StreamingAnalysis, rng, event_delay_ns: int = 0) -> None:
        """
        Hand everything over in batches of 1 to 300 messages of each topic, by receive time.

        An event goes in once every message received before it (``event_delay_ns`` later,
        for an event that reaches the node late) has; the topics are interleaved.
        """
        lists = {t: sorted(m, key=lambda x: x[0]) for t, m in self.topics.items()}
        taken = dict.fromkeys(lists, 0)
        for topic, log, msg in [*sorted(self.events, key=lambda x: x[1]), (None, None, None)]:
            limit = np.inf if log is None else log + event_delay_ns
            while True:
                left = {t: [m for m in lists[t][taken[t]:taken[t] + 300] if m[0] < limit]
                        for t in lists}
                if not any(left.values()):
                    break
                for name, messages in left.items():
                    batch = messages[:int(rng.integers(1, 300))]
                    taken[name] += len(batch)
                    analysis.add_messages(name, batch, decoder(name))
            if topic is not None:
                analysis.add_event(topic, log, msg)


def parameter_event(node: str, name: str, value: float) -> ParameterEvent:
    return ParameterEvent(node=node, changed_parameters=[Parameter(
        name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                        double_value=value))])


def loop_status(stamp_ns: int, **values) -> DiagnosticArray:
    msg = DiagnosticArray(status=[DiagnosticStatus(
        name='hyperarm_sim: loop', values=[KeyValue(key=k, value=str(v))
                                           for k, v in values.items()])])
    msg.header.stamp = stamp_of(stamp_ns)
    return msg


def assert_same(got: dict, expected: dict, rel: float = 1e-12) -> None:
    """Check that ``got`` has analyse's metrics, in its order, with the same values."""
    assert [k for k in got if k not in EXTRA] == list(expected)
    for key, value in expected.items():
        if isinstance(value, float):
            assert got[key] == pytest.approx(value, rel=rel, abs=1e-15), key
        elif key == 'parameter_changes':
            assert [{**c, 't': pytest.approx(c['t'], rel=1e-12)} for c in value] == \
                got[key], key
        else:
            assert got[key] == value, key


@pytest.fixture(scope='module')
def gravity() -> Preset:
    return Preset.load('gravity')


@pytest.fixture(scope='module')
def offline(gravity):
    """Run the demo's preset for 3 s in closed loop: q, q_t and tau at every tick."""
    return run_closed_loop(gravity, 3.0).result


def lockstep_run(rng, result, first: int = 0, stamp0: int = 0, answer=True) -> Run:
    run = Run()
    n = result.t.size
    stamps = stamp0 + np.arange(n, dtype=np.int64) * PERIOD
    sent = BASE_NS + first * PERIOD + np.arange(n, dtype=np.int64) * 1_300_000
    run.add_loop(rng, stamps, sent, result.q, result.q_t, result.tau, answer)
    return run


def test_a_streamed_run_gives_the_numbers_of_analyse(gravity, offline):
    rng = np.random.default_rng(7)
    run = lockstep_run(rng, offline)
    states = run.topics[STATE_TOPIC]
    states.insert(101, (states[100][0] + 5, states[100][1] + 5, states[100][2]))  # sent again
    odd = state_bytes(2_000 * PERIOD + 1, offline.q[0][:7], offline.q_t[0][:7])
    states.insert(2000, (states[1999][0] + 1, states[1999][1] + 1, odd))  # another node count
    commands = run.topics[COMMAND_TOPIC]
    commands.insert(301, commands[300])  # a second answer to one state
    del commands[1500:1503]  # three states lost between answers
    log = [m[0] for m in states]
    run.events += [
        (PARAMETER_EVENTS_TOPIC, log[0] - 10**8, parameter_event('/hyperarm_sim', 'dt',
                                                                 0.001)),
        (PARAMETER_EVENTS_TOPIC, log[800] + 7, parameter_event('/hyperarm_controller', 'k1',
                                                               24.0)),
        (PARAMETER_EVENTS_TOPIC, log[1200] + 3, parameter_event(
            '/hyperarm_controller', 'desired.amplitude', 0.5)),
        (PARAMETER_EVENTS_TOPIC, log[1300], parameter_event('/arm2/hyperarm_controller', 'k1',
                                                            99.0)),  # another arm's
        (DIAGNOSTICS_TOPIC, log[2500], loop_status(0, mode='lockstep', ticks=2500,
                                                   watchdog_events=2)),
        (PARAMETER_EVENTS_TOPIC, log[-1] + 10**6, parameter_event(
            '/hyperarm_controller', 'desired.amplitude', 0.4)),  # after the last state
    ]
    expected = run.reference(gravity.values)
    analysis = StreamingAnalysis(dict(gravity.values))
    run.feed(analysis, rng, event_delay_ns=300_000_000)  # events reach it late
    got = analysis.report()
    assert_same(got, expected)
    assert expected['lost_commands'] == 3 and expected['rejected_states'] == 1
    assert len(expected['parameter_changes']) == 4 and expected['watchdog_events'] == 2
    assert got['runs'] == 1 and got['previous_run'] is None
    assert got['streaming'] == {'latency_bin_ns': 1, 'settling_time_uncertainty_s': 0.0,
                                'decay_rate_from_groups': False, 'gravity_ratio_block': 1,
                                'late_parameter_changes': 0}
    assert analysis.report() == got  # a report changes nothing


def test_what_is_not_a_sum_is_the_very_number_of_analyse(gravity, offline):
    """
    Exact, bit for bit, once y itself is: here every state bends the tip node only.

    y = q @ kernel is one BLAS product in analyse and one per batch here, and BLAS may round a
    row's sum differently in another block; a single non-zero term rounds the same anywhere.
    """
    rng = np.random.default_rng(11)
    kernel = gravity.output.kernel
    tip = np.zeros((offline.t.size, kernel.size))
    tip[:, -1] = offline.e / kernel[-1]
    run = Run()
    stamps = np.arange(offline.t.size, dtype=np.int64) * PERIOD
    run.add_loop(rng, stamps, BASE_NS + stamps, tip, tip * 0.5, offline.tau)
    expected = run.reference(gravity.values)
    analysis = StreamingAnalysis(dict(gravity.values))
    run.feed(analysis, rng)
    got = analysis.report()
    for key, value in expected.items():
        if key in ('iae', 'ise', 'control_effort') or 'latency' in key:  # sums, interpolation
            assert got[key] == pytest.approx(value, rel=1e-13), key
        else:
            assert got[key] == value, key
    assert expected['decay_rate'] > 0 and expected['settling_time_s'] > 1.0


def test_a_lockstep_reset_starts_a_new_run(gravity, offline):
    """The stamp goes back to 0; commands and moments cross the reset out of step."""
    rng = np.random.default_rng(3)
    first, second = lockstep_run(rng, offline), lockstep_run(rng, offline, first=5000)
    analysis = StreamingAnalysis(dict(gravity.values))

    def give(topic: str, messages: list) -> None:
        for i in range(0, len(messages), 97):
            analysis.add_messages(topic, messages[i:i + 97], decoder(topic))
    give(STATE_TOPIC, first.topics[STATE_TOPIC])
    give(COMMAND_TOPIC, first.topics[COMMAND_TOPIC] + second.topics[COMMAND_TOPIC][:30])
    give(MOMENT_TOPIC, first.topics[MOMENT_TOPIC][:-6])
    give(STATE_TOPIC, second.topics[STATE_TOPIC][:50])  # early answers of the second run
    give(MOMENT_TOPIC, first.topics[MOMENT_TOPIC][-6:] + second.topics[MOMENT_TOPIC])
    give(STATE_TOPIC, second.topics[STATE_TOPIC][50:])  # late moments of the first run
    give(COMMAND_TOPIC, second.topics[COMMAND_TOPIC][30:])
    got = analysis.report()
    assert got['runs'] == 2
    assert_same(got, second.reference(gravity.values))
    assert_same(dict(got['previous_run']), first.reference(gravity.values))


def test_a_run_after_a_reset_starts_with_the_gains_then_in_force(gravity, offline):
    rng = np.random.default_rng(5)
    first, second = lockstep_run(rng, offline), lockstep_run(rng, offline, first=5000)
    both = Run()
    both.topics = {t: first.topics[t] + second.topics[t] for t in first.topics}
    change = parameter_event('/hyperarm_controller', 'k1', 30.0)
    both.events = [(PARAMETER_EVENTS_TOPIC, first.topics[STATE_TOPIC][-1][0] + 10**8, change)]
    analysis = StreamingAnalysis(dict(gravity.values))
    both.feed(analysis, rng)
    got = analysis.report()
    tuned = dict(gravity.values) | {'k1': 30.0}
    assert got['runs'] == 2 and got['k1'] == 30.0 and got['parameter_changes'] == []
    assert_same(got, second.reference(tuned))
    assert got['previous_run']['k1'] == 18.0


def free_run(rng, result, start_ns: int, offers: int) -> tuple[Run, int]:
    """Build a free run: ``offers`` copies of the initial state, then the loop, clock stamps."""
    run = Run()
    q0, v0 = result.q[0], result.q_t[0]
    n = result.t.size
    stamps = start_ns + np.arange(offers + n, dtype=np.int64) * PERIOD \
        + rng.integers(-20_000, 20_000, offers + n)
    q = np.concatenate((np.tile(q0, (offers, 1)), result.q))
    v = np.concatenate((np.tile(v0, (offers, 1)), result.q_t))
    tau = np.concatenate((np.full(offers, result.tau[0]), result.tau))
    run.add_loop(rng, stamps, stamps + 10_000, q, v, tau)
    return run, int(stamps[-1])


def test_a_free_run_reset_shows_as_the_initial_state_coming_back(gravity, offline):
    rng = np.random.default_rng(9)
    values = dict(gravity.values) | {'lockstep': False}
    first, end = free_run(rng, offline, BASE_NS, offers=4)
    second, _ = free_run(rng, offline, end + 50 * PERIOD, offers=6)
    both = Run()
    both.topics = {t: first.topics[t] + second.topics[t] for t in first.topics}
    # A loop status sent before the reset, that arrives after the second run's first states,
    # and the next one, whose ticks are fewer: the reset they show is the one already seen.
    old, new = first.topics[STATE_TOPIC][-20], second.topics[STATE_TOPIC][300]
    both.events = [(DIAGNOSTICS_TOPIC, second.topics[STATE_TOPIC][10][0],
                    loop_status(stamp_ns(old), mode='free_run', ticks=2990)),
                   (DIAGNOSTICS_TOPIC, new[0], loop_status(stamp_ns(new), mode='free_run',
                                                           ticks=300))]
    analysis = StreamingAnalysis(values)
    both.feed(analysis, rng)
    got = analysis.report()
    # The offered copies collapse into the run's first state: its time starts at the last.
    assert got['runs'] == 2 and got['states'] == offline.t.size
    second.events = both.events
    assert_same(got, second.reference(values))
    assert_same(dict(got['previous_run']), first.reference(values))


def test_the_wait_for_a_controller_is_no_part_of_a_free_run(gravity, offline):
    """A simulator that offered its initial state 0.5 s before the loop closed."""
    values = dict(gravity.values) | {'lockstep': False}
    rng = np.random.default_rng(4)
    waited, _ = free_run(rng, offline, BASE_NS, offers=500)
    at_once, _ = free_run(np.random.default_rng(4), offline, BASE_NS, offers=0)
    reference, streamed = waited.reference(values), StreamingAnalysis(values)
    waited.feed(streamed, rng)
    for got in (reference, streamed.report()):
        assert got['states'] == offline.t.size
        assert got['duration_s'] == pytest.approx(offline.t[-1], abs=5e-5)
        assert got['settling_time_s'] == pytest.approx(
            at_once.reference(values)['settling_time_s'], abs=1e-4)
    assert_same(streamed.report(), reference)


def test_a_free_run_reset_the_states_do_not_show_is_taken_from_the_loop_status(gravity,
                                                                               offline):
    """``start: immediately``: no initial state after the reset; the ticks go back."""
    rng = np.random.default_rng(13)
    values = dict(gravity.values) | {'lockstep': False}
    first, end = free_run(rng, offline, BASE_NS, offers=0)
    second, _ = free_run(rng, offline, end + PERIOD, offers=0)
    for run, ticks in ((first, 1), (second, 2)):  # stepped before the first state is sent
        run.topics = {t: m[ticks:] for t, m in run.topics.items()}
    status_at = second.topics[STATE_TOPIC][700]  # the status after the reset: 0.7 s late
    boundary = stamp_ns(status_at)
    both = Run()
    both.topics = {t: first.topics[t] + second.topics[t] for t in first.topics}
    before = first.topics[STATE_TOPIC][1500]
    both.events = [(DIAGNOSTICS_TOPIC, before[0], loop_status(stamp_ns(before), mode='free_run',
                                                              ticks=1500)),
                   (DIAGNOSTICS_TOPIC, status_at[0] - 1, loop_status(boundary, mode='free_run',
                                                                     ticks=700))]
    analysis = StreamingAnalysis(values)
    both.feed(analysis, rng)
    got = analysis.report()
    assert got['runs'] == 2 and got['states'] == offline.t.size - 2 - 700
    late = Run()
    late.topics = {t: [m for m in msgs if stamp_ns(m, t) >= boundary]
                   for t, msgs in second.topics.items()}
    late.events = both.events[1:]
    assert_same(got, late.reference(values))


# --- the bounded summaries ---------------------------------------------------------------
def series_cases(rng) -> list[np.ndarray]:
    """Return sequences with what the stack must get right: oscillation, ties, plateaus."""
    t = np.arange(4000) * 1e-3
    decay = np.exp(-1.3 * t)
    return [
        -0.6 * decay * np.cos(7 * t) + 0.01,
        -0.6 * decay * np.cos(7 * t) + 0.01 + 1e-4 * rng.standard_normal(t.size),
        0.3 * decay,  # monotone: every sample is a record
        np.round(0.3 * decay * np.cos(3 * t), 3),  # plateaus and ties everywhere
        np.concatenate((np.full(1000, 0.2), 0.2 * np.exp(-2 * t[:3000]))),
        np.concatenate((0.5 * decay[:2000], np.full(2000, 0.5 * decay[1999]))),
        rng.integers(-3, 4, t.size).astype(float),
    ]


@pytest.mark.parametrize('case', range(7))
def test_the_records_give_settling_time_and_decay_rate_exactly(case):
    rng = np.random.default_rng(case)
    e = series_cases(rng)[case]
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, e.size))
    t -= t[0]
    upper, lower = SuffixRecords(), SuffixRecords()
    i = 0
    while i < e.size:
        j = min(e.size, i + int(rng.integers(1, 400)))
        upper.push(e[i:j], t[i:j], i)
        lower.push(-e[i:j], t[i:j], i)
        i = j
    ef = e[-1]
    top = float(np.abs(e - ef).max())
    settling, span = records_settling_time(upper, lower, e.size, t[-1], ef, top)
    assert settling == settling_time(t, e) and span == 0.0
    decay, grouped = records_decay_rate(upper, lower, ef, top)
    expected = fitted_decay_rate(t, e)
    if grouped:  # a fit over groups of equal values: the same least squares, to rounding
        assert decay == pytest.approx(expected, rel=1e-9)
    else:
        assert decay == expected or (np.isnan(decay) and np.isnan(expected))
    if case in (4, 5):  # a plateau of equal values is one group
        assert upper.size <= e.size - 999


def test_records_merged_where_e_creeps_leave_both_metrics_exact():
    """A transient, then a slow creep to rest that makes every sample a record (55 000)."""
    t = np.arange(60_000) * 1e-3
    e = 0.5 * np.exp(-1.3 * t) * np.cos(6 * t) + 0.004 * np.exp(-0.1 * t) + 0.013
    upper, lower = push_all(e, t, 250)
    assert upper.size <= streaming_run.RECORD_LIMIT and upper.merges > 0
    ef, top = e[-1], float(np.abs(e - e[-1]).max())
    settling, span = records_settling_time(upper, lower, e.size, t[-1], ef, top)
    assert settling == settling_time(t, e) and span == 0.0
    decay, grouped = records_decay_rate(upper, lower, ef, top)
    assert decay == fitted_decay_rate(t, e) and not grouped


def test_merged_records_bound_the_settling_time_by_their_stated_span(monkeypatch):
    """A slow monotone drift from the start, merged far past the limit: the answer moves."""
    monkeypatch.setattr(streaming_run, 'RECORD_LIMIT', 256)
    t = np.arange(60_000) * 1e-3
    e = 0.4 * np.exp(-0.08 * t) + 1e-6 * np.sin(40 * t)
    upper, lower = push_all(e, t, 500)
    assert upper.size <= 256 and upper.merges > 0
    ef, top = e[-1], float(np.abs(e - e[-1]).max())
    settling, span = records_settling_time(upper, lower, e.size, t[-1], ef, top)
    expected = settling_time(t, e)
    assert span > 0 and settling - span <= expected <= settling
    decay, grouped = records_decay_rate(upper, lower, ef, top)
    assert grouped and decay == pytest.approx(fitted_decay_rate(t, e), rel=0.05)


def push_all(e: np.ndarray, t: np.ndarray, batch: int) -> tuple[SuffixRecords, SuffixRecords]:
    upper, lower = SuffixRecords(), SuffixRecords()
    for i in range(0, e.size, batch):
        upper.push(e[i:i + batch], t[i:i + batch], i)
        lower.push(-e[i:i + batch], t[i:i + batch], i)
    return upper, lower


def test_latency_percentiles_are_exact_to_half_a_bin():
    rng = np.random.default_rng(2)
    few = rng.integers(50_000, 2_000_000, 3000)
    histogram = LatencyHistogram()
    histogram.add(few)
    assert histogram.width == 1
    for p in (50, 99):
        assert histogram.percentile_ms(p) == pytest.approx(np.percentile(few * 1e-6, p),
                                                           rel=1e-12)
    many = np.concatenate((rng.lognormal(np.log(4e5), 0.6, 400_000).astype(np.int64),
                           [-30_000, 80_000_000_000]))  # one negative, one of 80 s
    histogram = LatencyHistogram()
    for chunk in np.array_split(many, 97):
        histogram.add(chunk)
    assert histogram.width > 1 and histogram.keys.size <= streaming_run.LATENCY_KEYS
    for p in (0, 1, 50, 99, 99.9, 100):
        assert abs(histogram.percentile_ms(p) - np.percentile(many * 1e-6, p)) \
            <= (histogram.width / 2) * 1e-6 + 1e-12


def test_gravity_ratio_blocks_are_exact_then_bracket_analyse(monkeypatch):
    monkeypatch.setattr(streaming_run, 'RATIO_LIMIT', 64)
    rng = np.random.default_rng(4)
    ratios = rng.random(5000)
    for n in (40, 64, 5000):
        blocks = RatioBlocks()
        for chunk in np.array_split(ratios[:n], 13):
            blocks.extend(chunk)
        got = blocks.largest(gravity_rows(n))
        expected = max(ratios[i] for i in gravity_rows(n))
        if n <= 64:
            assert got == expected and blocks.width == 1
        else:
            assert expected <= got <= ratios[:n].max() and blocks.width == 128


def test_an_hour_at_1_khz_stays_in_bounded_summaries(gravity, monkeypatch):
    """The summaries stop growing: here with small limits, so that the test is short."""
    for name, value in (('RECORD_LIMIT', 128), ('RATIO_LIMIT', 256), ('LATENCY_KEYS', 128),
                        ('MATCH_WINDOW', 500)):
        monkeypatch.setattr(streaming_run, name, value)
    rng = np.random.default_rng(6)
    analysis = StreamingAnalysis(dict(gravity.values) | {'lockstep': False})
    shape = gravity.law.q_desired
    n, batch, sizes = 120_000, 100, []
    for i in range(0, n, batch):
        k = np.arange(i, i + batch)
        stamps = BASE_NS + k * PERIOD
        a = 1.0 + 0.5 * np.exp(-k * 1e-5) + 1e-7 * rng.standard_normal(batch)
        q = a[:, None] * shape[None]
        fields = {'position': q, 'velocity': np.zeros_like(q), 'effort': np.zeros_like(q)}
        analysis.add_series(STATE_TOPIC, StampedSeries(stamps, stamps + 10**5, stamps, fields))
        sent = stamps + rng.integers(1, 10**7, batch)
        analysis.add_series(COMMAND_TOPIC, StampedSeries(stamps, sent, sent,
                                                         {'torque_z': np.ones(batch)}))
        analysis.add_series(MOMENT_TOPIC, StampedSeries(stamps, stamps, stamps,
                                                        {'torque_z': np.ones(batch)}))
        if i % 20_000 == 0:
            sizes.append(footprint(analysis.current))
    run = analysis.current
    assert run.window_stamp.size <= 2 * 500 and run.tail_t.size <= 2_100
    assert run.upper.size <= 128 and run.latency.keys.size <= 128 and run.ratios.size <= 256
    assert sizes[-1] <= sizes[1] * 1.05  # nothing grows with the run
    got = analysis.report()
    assert got['states'] == n and got['answered_states'] == n and got['lost_commands'] == 0
    assert got['streaming']['latency_bin_ns'] > 1 and got['streaming']['gravity_ratio_block'] > 1


def footprint(run) -> int:
    """Bytes held in the run's arrays."""
    total = 0
    for value in vars(run).values():
        if isinstance(value, np.ndarray):
            total += value.nbytes
        elif isinstance(value, SuffixRecords):
            total += sum(a.nbytes for a in value._a.values())
        elif isinstance(value, (LatencyHistogram, RatioBlocks)):
            total += sum(a.nbytes for a in vars(value).values() if isinstance(a, np.ndarray))
    return total
