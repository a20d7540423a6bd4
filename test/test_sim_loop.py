# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The simulator's loop on a fake clock: timing, watchdog, lockstep, gating and its books."""

from dataclasses import dataclass, replace
import math

from hyperarm_control.law.presets import Preset
from hyperarm_sim.config.loop_settings import (LoopSettings, NS_PER_S, START_IMMEDIATELY,
                                               START_ON_FIRST_COMMAND)
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.loop.sim_loop import MAX_CATCH_UP_S, SimLoop, START_POLL_NS
from hyperarm_sim.physics.stepper import ArmState, Trajectory, VerletStepper
import numpy as np
import pytest

START = 7_000_000_000
"""Monotonic time of the loop's construction [ns]: anything but 0."""

DIAGNOSTIC_KEYS = {
    'mode', 'sim_time_s', 'ticks', 'cfl_number', 'applied_moment', 'watchdog_active',
    'watchdog_events', 'step_overruns', 'dropped_commands', 'clamped_commands',
    'answered_commands', 'lost_commands', 'late_commands', 'lockstep_retries',
    'latency_p50_ms', 'latency_p99_ms', 'latency_max_ms', 'diverged', 'wall_s', 'start',
    'stale_commands', 'open_loop_s', 'recovery_window_s', 'recovery_window_exceeded', 'paused'}


@dataclass
class Sent:
    """One state as the node would have published it."""

    stamp_ns: int
    t: float
    q: np.ndarray
    v: np.ndarray
    applied: float


class FakeNode:
    """The node's side of :class:`SimOutputs`: keeps what goes out; readers and writers set."""

    def __init__(self, readers: int = 1, writers: int = 1) -> None:
        self.readers, self.writers = readers, writers
        self.all_read = True
        self.states: list[Sent] = []
        self.backbones: list[tuple[int, float]] = []
        self.logs: list[tuple[str, str]] = []

    def publish_state(self, stamp_ns: int, state: ArmState, applied: float) -> None:
        self.states.append(Sent(stamp_ns, state.t, state.q.copy(), state.v.copy(), applied))

    def publish_backbone(self, stamp_ns: int, state: ArmState) -> None:
        self.backbones.append((stamp_ns, state.t))

    def state_readers(self) -> int:
        return self.readers

    def command_writers(self) -> int:
        return self.writers

    def every_output_read(self) -> bool:
        return self.all_read

    def log(self, level: str, text: str) -> None:
        self.logs.append((level, text))


class Rig:
    """
    A loop on a fake monotonic clock that also serves as the node's ROS clock.

    It starts immediately unless told otherwise, so that stepping, catch-up and the watchdog
    are seen from the first period; the default start is tested on its own.
    """

    def __init__(self, preset: Preset, readers: int = 1, writers: int = 1, **changes) -> None:
        self.preset = preset
        self.now = START
        self.node = FakeNode(readers, writers)
        changes.setdefault('start', START_IMMEDIATELY)
        self.settings = replace(LoopSettings.from_values(preset.values), **changes)
        self.loop = SimLoop(preset.stepper, preset.sim, self.settings, self.node,
                            lambda: self.now, self.now)
        self.period = self.settings.period_ns

    def run_until(self, until_ns: int) -> None:
        """Serve every deadline up to ``until_ns`` on time, as the loop thread would."""
        while True:
            due = self.loop.next_deadline_ns(self.now)
            if due is None or due > until_ns:
                break
            self.now = max(self.now, due)
            self.loop.on_deadline(self.now)
        self.now = until_ns

    def wake_at(self, when_ns: int) -> None:
        """One late deadline: the thread woke up at ``when_ns``."""
        self.now = when_ns
        self.loop.on_deadline(when_ns)

    def command(self, tau: float | None, stamp_ns: int, after_ns: int = 1_000) -> None:
        """Deliver a command ``after_ns`` from now."""
        self.now += after_ns
        self.loop.on_command(tau, stamp_ns, self.now)

    def diagnostics(self) -> tuple[str, str, dict[str, str]]:
        return self.loop.diagnostics(self.now)


def offline(preset: Preset, moments: list[float]) -> list[ArmState]:
    """States after each tick of a fresh stepper holding ``moments[k]`` in tick k."""
    stepper = VerletStepper(preset.model, preset.values['dt'])
    state, out = preset.initial_state(), []
    for tau in moments:
        assert not stepper.hold(state, 1, preset.sim.steps_per_tick, tau).diverged
        out.append(state.copy())
    return out


def assert_same_states(sent: list[Sent], expected: list[ArmState]) -> None:
    assert len(sent) == len(expected)
    for got, want in zip(sent, expected):
        assert got.t == pytest.approx(want.t, abs=1e-12)
        np.testing.assert_allclose(got.q, want.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.v, want.v, rtol=0, atol=1e-12)


@pytest.fixture(scope='module')
def bent(stable: Preset) -> Preset:
    """Start the stable preset from a bent shape, so that every mode of the state moves."""
    return stable.replace(initial__amplitude=0.4, initial__wavenumber=2.0)


# --- settings ----------------------------------------------------------------------------
def test_settings_come_from_the_schema_values_and_reject_bad_ones(stable):
    settings = LoopSettings.from_values(stable.values)
    assert settings.period_ns == 1_000_000 and settings.backbone_every == 50
    assert settings.safe_moment == -3.8 and settings.tau_limit == 18.85
    assert settings.readers_needed == 0
    assert replace(settings, lockstep=True).readers_needed == 1  # lockstep needs a reader
    for bad in ({'wait_for_subscribers': -1}, {'tau_limit': 0.0}, {'tau_limit': math.nan},
                {'tau_limit': math.inf},
                {'command_timeout': 0.0}, {'stop_after': -1.0}, {'safe_moment': math.inf},
                {'period_ns': 0}, {'backbone_every': 0}):
        with pytest.raises(ParameterError):
            replace(settings, **bad)


def test_a_bad_live_value_is_refused_and_the_old_one_stays(stable):
    rig = Rig(stable)
    with pytest.raises(ParameterError, match='command_timeout'):
        rig.loop.set_command_timeout(0.0)
    assert rig.loop.settings.command_timeout == 0.1
    rig.loop.set_stop_after(2.5)
    rig.loop.set_safe_moment(1.25)
    assert (rig.loop.settings.stop_after, rig.loop.settings.safe_moment) == (2.5, 1.25)


# --- free run ----------------------------------------------------------------------------
def test_free_run_steps_one_tick_per_elapsed_period_as_the_stepper_holds(bent):
    rig = Rig(bent)
    k = 40
    rig.run_until(START + k * rig.period)  # the first deadline starts the clock at START
    states = rig.node.states
    assert rig.loop.books.ticks == k and len(states) == k
    assert [s.stamp_ns for s in states] == [START + j * rig.period for j in range(1, k + 1)]
    assert_same_states(states, offline(bent, [-3.8] * k))
    state = bent.initial_state()  # and k ticks in one call of the stepper land there too
    VerletStepper(bent.model, bent.values['dt']).hold(state, k, 1, -3.8)
    np.testing.assert_allclose(states[-1].q, state.q, rtol=0, atol=1e-12)
    level, message, values = rig.diagnostics()
    assert set(values) == DIAGNOSTIC_KEYS
    assert values['mode'] == 'free_run' and values['ticks'] == str(k)
    assert values['step_overruns'] == '0' and float(values['sim_time_s']) == pytest.approx(0.04)


def test_a_late_deadline_catches_up_and_counts_the_overruns(bent):
    rig = Rig(bent)
    rig.run_until(START)
    rig.wake_at(START + 5 * rig.period + rig.period // 2)
    assert rig.loop.books.ticks == 5 and rig.loop.books.overruns == 4
    assert len(rig.node.states) == 1  # one state for the five periods
    assert_same_states(rig.node.states, offline(bent, [-3.8] * 5)[-1:])
    assert rig.loop.next_deadline_ns(rig.now) == START + 6 * rig.period


def test_catch_up_steps_at_most_max_catch_up_and_drops_the_rest(bent):
    rig = Rig(bent)
    rig.run_until(START)
    most = round(MAX_CATCH_UP_S * 1e9 / rig.period)
    rig.wake_at(START + 3 * most * rig.period)
    assert rig.loop.books.ticks == most and rig.loop.books.overruns == 3 * most - 1
    assert rig.node.states[-1].t == pytest.approx(MAX_CATCH_UP_S, abs=1e-12)
    assert rig.loop.next_deadline_ns(rig.now) == rig.now + rig.period  # on time again
    rig.run_until(rig.now + rig.period)
    assert rig.loop.books.ticks == most + 1


def test_backbone_goes_out_once_per_backbone_every_ticks(bent):
    rig = Rig(bent)
    rig.run_until(START + 200 * rig.period)
    assert [t for _, t in rig.node.backbones] == pytest.approx([0.001, 0.05, 0.1, 0.15, 0.2])
    rig.wake_at(START + 320 * rig.period)  # a jump past two cadence points: one backbone
    rig.run_until(START + 349 * rig.period)
    assert [t for _, t in rig.node.backbones[5:]] == pytest.approx([0.32])


# --- watchdog and commands ---------------------------------------------------------------
def test_watchdog_holds_the_limited_safe_moment_until_commands_come_and_after_they_stop(bent):
    rig = Rig(bent, tau_limit=2.0, command_timeout=0.01)  # 10 periods
    rig.run_until(START + 3 * rig.period)
    assert rig.diagnostics()[0] == 'WARN'  # no command yet: the safe moment, limited
    rig.command(50.0, rig.node.states[-1].stamp_ns, after_ns=rig.period // 2)
    rig.run_until(START + 20 * rig.period)
    # stale once older than 10 periods: from the deadline 10.5 periods after it
    applied = [s.applied for s in rig.node.states]
    assert applied == [-2.0] * 3 + [2.0] * 10 + [-2.0] * 7
    assert_same_states(rig.node.states, offline(bent, applied))
    books = rig.loop.books
    assert books.clamped == 1 and books.watchdog_events == 1 and books.watchdog_active
    assert [level for level, text in rig.node.logs if 'safe moment' in text] == ['warn']
    level, message, values = rig.diagnostics()
    assert level == 'WARN' and message.endswith('holding safe moment -2 N m')
    assert values['clamped_commands'] == '1' and values['watchdog_events'] == '1'


def test_non_finite_and_undecodable_commands_are_dropped_and_the_last_good_one_stays(bent):
    rig = Rig(bent)
    rig.run_until(START + 2 * rig.period)
    rig.command(1.5, rig.node.states[-1].stamp_ns)
    for bad in (math.nan, math.inf, -math.inf, None, None):
        rig.command(bad, rig.node.states[-1].stamp_ns)
    rig.run_until(START + 6 * rig.period)
    assert [s.applied for s in rig.node.states] == [-3.8] * 2 + [1.5] * 4
    books = rig.loop.books
    assert books.dropped == 5 and books.command == 1.5 and books.stats.answered_count == 1
    assert len([t for _, t in rig.node.logs if 'dropped' in t]) == 1  # one warning a second
    assert rig.diagnostics()[2]['dropped_commands'] == '5'


def test_answers_are_timed_from_their_state(bent):
    rig = Rig(bent)
    rig.run_until(START + rig.period)
    rig.command(0.0, rig.node.states[-1].stamp_ns, after_ns=300_000)
    values = rig.diagnostics()[2]
    assert values['answered_commands'] == '1'
    assert float(values['latency_p50_ms']) == pytest.approx(0.3, abs=0.001)
    assert float(values['latency_max_ms']) == pytest.approx(0.3, abs=1e-9)


# --- lockstep ----------------------------------------------------------------------------
def test_lockstep_steps_one_period_per_answer_and_nothing_on_a_wrong_stamp(bent):
    rig = Rig(bent, lockstep=True)
    rig.run_until(START)
    assert [(s.stamp_ns, s.t) for s in rig.node.states] == [(0, 0.0)]
    rig.command(1.0, rig.period)  # answers a state that was never sent
    rig.command(1.0, -1)
    assert len(rig.node.states) == 1 and rig.loop.books.ticks == 0
    rig.command(1.0, 0)
    assert [s.stamp_ns for s in rig.node.states] == [0, rig.period]
    assert_same_states(rig.node.states[1:], offline(bent, [1.0]))
    rig.command(1.0, 0)  # the same answer again: that state is no longer awaited
    assert len(rig.node.states) == 2


def test_lockstep_sends_an_unanswered_state_again_after_command_timeout(bent):
    rig = Rig(bent, lockstep=True)
    rig.run_until(START)
    timeout = rig.settings.timeout_ns
    rig.run_until(START + timeout - 1)
    assert len(rig.node.states) == 1
    rig.run_until(START + timeout)
    assert [s.stamp_ns for s in rig.node.states] == [0, 0] and rig.loop.books.retries == 1
    assert rig.loop.books.ticks == 0
    rig.command(0.5, 0)
    assert rig.loop.next_deadline_ns(rig.now) == rig.now + timeout
    assert rig.diagnostics()[2]['lockstep_retries'] == '1'


def test_a_lockstep_run_equals_offline_stepping_of_the_same_closed_loop(bent):
    rig, law, ticks = Rig(bent, lockstep=True), bent.law, 300
    rig.run_until(START)
    for _ in range(ticks):
        last = rig.node.states[-1]
        rig.command(law(last.q, last.v), last.stamp_ns, after_ns=20_000)
    states = rig.node.states
    assert [s.stamp_ns for s in states] == [k * rig.period for k in range(ticks + 1)]
    record = Trajectory(ticks, bent.model.nodes)
    final = bent.initial_state()
    VerletStepper(bent.model, bent.values['dt']).advance(final, ticks, 1, law.feedback, record)
    np.testing.assert_allclose([s.q for s in states[:-1]], record.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose([s.v for s in states[:-1]], record.v, rtol=0, atol=1e-12)
    np.testing.assert_allclose(states[-1].q, final.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose([s.applied for s in states[1:]], record.tau, rtol=0, atol=1e-12)
    assert rig.loop.books.stats.answered_count == ticks and rig.loop.books.retries == 0


# --- start gating ------------------------------------------------------------------------
def test_nothing_goes_out_before_the_readers_are_there(bent):
    rig = Rig(bent, readers=1, wait_for_subscribers=2)
    rig.run_until(START + 100 * START_POLL_NS)
    assert rig.node.states == [] and rig.loop.books.ticks == 0
    poll = rig.loop.next_deadline_ns(rig.now)
    assert poll == START + 101 * START_POLL_NS  # polled every START_POLL_NS
    rig.node.readers = 2
    rig.run_until(poll + rig.period)
    assert [(s.stamp_ns, s.t) for s in rig.node.states] == [(poll + rig.period, 0.001)]


def test_a_recorder_that_follows_only_some_outputs_holds_the_start(bent):
    rig = Rig(bent, readers=2, wait_for_subscribers=2, wait_for_all_readers=True)
    rig.node.all_read = False  # the state has its readers, the moment not yet
    rig.run_until(START + 10 * START_POLL_NS)
    assert rig.node.states == []
    rig.node.all_read = True
    rig.run_until(START + 11 * START_POLL_NS + rig.period)
    assert [s.t for s in rig.node.states] == [0.001]


@pytest.mark.parametrize('readers, writers', [(1, 0), (0, 1)])
def test_lockstep_waits_for_a_reader_and_a_command_writer(bent, readers, writers):
    rig = Rig(bent, readers, writers, lockstep=True)
    rig.run_until(START + 10 * START_POLL_NS)
    assert rig.node.states == []
    rig.node.readers, rig.node.writers = 1, 1
    rig.run_until(START + 11 * START_POLL_NS)
    assert [s.stamp_ns for s in rig.node.states] == [0]


def test_by_default_time_waits_for_a_command_and_the_initial_state_is_offered_meanwhile(bent):
    assert LoopSettings.from_values(bent.values).start == START_ON_FIRST_COMMAND  # the default
    rig = Rig(bent, start=START_ON_FIRST_COMMAND)
    assert rig.diagnostics()[1].startswith('waiting for a controller')
    rig.run_until(START + 30 * rig.period)  # no controller: the arm stays where it is
    offers = rig.node.states
    assert [s.stamp_ns for s in offers] == [START + k * rig.period for k in range(31)]
    assert all(s.t == 0.0 and s.applied == -3.8 for s in offers)
    np.testing.assert_array_equal(offers[-1].q, bent.initial_state().q)
    assert rig.loop.books.ticks == 0 and rig.diagnostics()[0] == 'OK'
    rig.command(0.0, 12345)  # answers nothing that went out
    assert not rig.loop.books.started
    rig.command(0.0, offers[20].stamp_ns, after_ns=1234)
    answered_at = rig.now
    assert rig.loop.next_deadline_ns(rig.now) == answered_at + rig.period
    rig.run_until(answered_at + rig.period)
    assert [(s.stamp_ns, s.t, s.applied) for s in rig.node.states[31:]] == [
        (answered_at + rig.period, 0.001, 0.0)]
    assert rig.diagnostics()[1] == 'running'


def test_offers_the_controller_skipped_or_answered_after_the_start_are_not_lost(bent):
    rig = Rig(bent, start=START_ON_FIRST_COMMAND)
    rig.run_until(START + 30 * rig.period)
    offers = rig.node.states
    rig.command(0.0, offers[3].stamp_ns)  # a slow first answer: the run starts
    rig.command(0.0, offers[25].stamp_ns)  # offers 4 to 24 overwritten, 25 still in flight
    rig.run_until(rig.now + 3 * rig.period)
    for sent in rig.node.states[31:]:
        rig.command(0.0, sent.stamp_ns)
    values = rig.diagnostics()[2]
    assert values['lost_commands'] == '0' and values['answered_commands'] == '3'
    rig.run_until(rig.now + 3 * rig.period)
    rig.command(0.0, rig.node.states[-1].stamp_ns)  # two of the run's states unanswered
    assert rig.diagnostics()[2]['lost_commands'] == '2'


def test_start_immediately_steps_under_the_safe_moment_from_the_first_period(bent):
    rig = Rig(bent, start=START_IMMEDIATELY, recovery_window=0.02)
    rig.run_until(START + 15 * rig.period)
    assert rig.loop.books.ticks == 15 and {s.applied for s in rig.node.states} == {-3.8}
    level, message, values = rig.diagnostics()
    assert level == 'WARN' and 'stale for 0.015 s of the 0.02 s recovery window, nearing' \
        in message and values['open_loop_s'] == '0.015'
    rig.run_until(START + 25 * rig.period)  # from t = 0 on, the arm has been in open loop
    assert rig.diagnostics()[0] == 'ERROR' and rig.loop.books.window_exceeded_events == 1


# --- commands that stop: hold or pause, and the recovery window --------------------------
def answer_every_state(rig: Rig, until_ns: int) -> None:
    """Answer each state at once with the moment 0, as a controller would, up to ``until_ns``."""
    while rig.now < until_ns:
        rig.run_until(rig.now + rig.period)
        rig.command(0.0, rig.node.states[-1].stamp_ns)


def test_hold_steps_on_under_the_safe_moment_and_reports_the_recovery_window(bent):
    rig = Rig(bent, recovery_window=0.05, command_timeout=0.01)
    answer_every_state(rig, START + 20 * rig.period)
    rig.run_until(START + 45 * rig.period)  # the controller stops after 20 periods
    level, message, values = rig.diagnostics()
    assert level == 'WARN' and 'of the 0.05 s recovery window' in message
    assert 'nearing' not in message and values['recovery_window_s'] == '0.05'
    rig.run_until(START + 60 * rig.period)
    assert 'nearing' in rig.diagnostics()[1]
    rig.run_until(START + 90 * rig.period)
    level, message, values = rig.diagnostics()
    assert level == 'ERROR' and 'past the 0.05 s recovery window' in message
    assert values['recovery_window_exceeded'] == '1'
    # stale from 10.5 periods after the last command: the deadline of tick 31
    assert float(values['open_loop_s']) == pytest.approx(0.060, abs=1e-9)
    logs = [(level, text) for level, text in rig.node.logs if 'recovery window' in text]
    assert [level for level, _ in logs] == ['warn', 'error']
    assert rig.loop.books.ticks == 90  # time ran on all along: hold is what the arm does
    answer_every_state(rig, rig.now + 5 * rig.period)
    assert rig.diagnostics()[:2] == ('OK', 'running')


def test_pause_stops_simulated_time_while_commands_are_stale_and_resumes_with_them(bent):
    rig = Rig(bent, stale_commands='pause', command_timeout=0.01, recovery_window=0.05)
    answer_every_state(rig, START + 20 * rig.period)
    before = rig.loop.books.state.copy()
    rig.run_until(START + 500 * rig.period)  # a controller restarted: far past the window
    books = rig.loop.books
    # stale from 10.5 periods after the last command, at the deadline of tick 31
    assert books.ticks == 30 and books.paused and books.window_exceeded_events == 0
    assert rig.node.states[-1].t == pytest.approx(0.030, abs=1e-12)  # offered, standing still
    assert rig.node.states[-1].stamp_ns == START + 500 * rig.period
    level, message, values = rig.diagnostics()
    assert level == 'WARN' and message.startswith('paused at t = 0.03 s')
    assert values['paused'] == 'true' and values['open_loop_s'] == '0'
    np.testing.assert_array_equal(books.state.q, rig.node.states[-1].q)
    assert not np.array_equal(before.q, books.state.q)  # the pause froze the held state
    rig.command(0.0, rig.node.states[-1].stamp_ns)  # the new controller answers
    rig.run_until(rig.now + 3 * rig.period)
    assert rig.loop.books.ticks == 33 and not rig.loop.books.paused  # no catch-up burst
    assert rig.loop.books.overruns == 0
    assert [level for level, text in rig.node.logs if 'paused' in text] == ['warn']
    assert any('runs on from t = 0.03 s' in text for _, text in rig.node.logs)


def test_stale_commands_can_be_switched_live(bent):
    rig = Rig(bent, command_timeout=0.01)
    answer_every_state(rig, START + 20 * rig.period)
    rig.loop.set_stale_commands('pause')
    rig.run_until(START + 100 * rig.period)
    assert rig.loop.books.ticks == 30
    with pytest.raises(ParameterError, match='stale_commands'):
        rig.loop.set_stale_commands('freeze')
    rig.loop.set_stale_commands('hold')
    rig.run_until(START + 110 * rig.period)
    assert rig.loop.books.ticks == 40


# --- the end of a run, and a new one -----------------------------------------------------
@pytest.mark.parametrize('lockstep', [False, True])
def test_stop_after_counts_whole_periods_not_a_drifting_float_sum(lockstep):
    """12 s is 12000 periods: t summed tick by tick ends a hair below 12 and must not step on."""
    # c = 0: the arm is stable in open loop, so 12 s of the safe moment do not diverge it
    rig = Rig(Preset.load('stable', ['arm.elastic=0.0']), lockstep=lockstep, stop_after=12.0)
    rig.run_until(START)
    if lockstep:
        while not rig.loop.books.finished:
            rig.command(0.0, rig.node.states[-1].stamp_ns)
    else:
        rig.run_until(START + 13 * NS_PER_S)
    assert rig.loop.books.ticks == 12000 and rig.loop.books.finished
    rig.loop.set_stop_after(12.005)  # a later stop lets the run go on, five periods more
    assert not rig.loop.books.finished
    if lockstep:
        for _ in range(5):
            rig.command(0.0, rig.node.states[-1].stamp_ns)
    else:
        rig.run_until(rig.now + 5 * rig.period)
    assert rig.loop.books.ticks == 12005 and rig.loop.books.finished


def test_stop_after_finishes_at_the_stop_time(bent):
    rig = Rig(bent, stop_after=0.02)
    rig.run_until(START)
    rig.wake_at(START + 50 * rig.period)  # a late deadline does not step past the stop
    assert rig.loop.books.ticks == 20 and rig.loop.books.finished
    assert rig.node.states[-1].t == pytest.approx(0.02, abs=1e-12)
    assert rig.loop.next_deadline_ns(rig.now) is None
    rig.wake_at(START + 60 * rig.period)
    assert len(rig.node.states) == 1
    level, message, values = rig.diagnostics()
    assert (level, message) == ('OK', 'finished at t = 0.02 s')
    assert float(values['wall_s']) == pytest.approx(50 * rig.period * 1e-9)


def test_lockstep_publishes_the_state_that_reaches_stop_after_then_stops(bent):
    rig = Rig(bent, lockstep=True, stop_after=0.005)
    rig.run_until(START)
    for _ in range(8):
        rig.command(0.0, rig.node.states[-1].stamp_ns)
    assert rig.loop.books.ticks == 5 and rig.node.states[-1].t == pytest.approx(0.005)
    assert rig.loop.next_deadline_ns(rig.now) is None


def test_a_huge_finite_command_is_clipped_to_the_limit_and_counted(bent):
    rig = Rig(bent, lockstep=True)
    rig.run_until(START)
    limit = rig.settings.tau_limit
    for k, tau in enumerate((1e300, -1.7e308, 5e-324, 1.0)):
        rig.command(tau, rig.node.states[-1].stamp_ns)
        assert abs(rig.node.states[-1].applied) <= limit
    assert [s.applied for s in rig.node.states[1:]] == [limit, -limit, 5e-324, 1.0]
    assert rig.loop.books.clamped == 2 and not rig.loop.books.diverged
    assert all(np.isfinite(s.q).all() and np.isfinite(s.v).all() for s in rig.node.states)


def test_divergence_stops_stepping_publishes_nothing_non_finite_and_reset_restarts(bent):
    rig = Rig(bent, lockstep=True, tau_limit=1e300)  # an actuator that can break the arm
    rig.run_until(START)
    rig.command(1.0, 0)
    rig.command(1e300, rig.node.states[-1].stamp_ns)
    assert rig.loop.books.diverged and len(rig.node.states) == 2
    assert [level for level, _ in rig.node.logs] == ['error']
    rig.command(0.0, rig.period)
    rig.run_until(rig.now + 10 * rig.settings.timeout_ns)
    assert len(rig.node.states) == 2 and rig.loop.next_deadline_ns(rig.now) is None
    assert all(np.isfinite(s.q).all() and np.isfinite(s.v).all() for s in rig.node.states)
    level, _, values = rig.diagnostics()
    assert level == 'ERROR' and values['diverged'] == 'true'

    rig.loop.reset(rig.now)
    books = rig.loop.books
    assert (books.ticks, books.state.t, books.stats.answered_count, books.diverged) == \
        (0, 0.0, 0, False)
    rig.run_until(rig.now)
    rig.command(1.0, 0)
    assert_same_states(rig.node.states[2:], [bent.initial_state()] + offline(bent, [1.0]))
    assert rig.diagnostics()[2]['answered_commands'] == '1'


def test_an_unstable_arm_diverges_and_stepping_stops_before_a_non_finite_state(section4):
    unstable = section4.replace(initial__amplitude=1.0)
    rig = Rig(unstable, safe_moment=60.0)
    rig.run_until(START)
    for second in range(1, 120):
        rig.wake_at(START + second * 1_000_000_000)
        if rig.loop.books.diverged:
            break
    assert rig.loop.books.diverged and rig.loop.next_deadline_ns(rig.now) is None
    count, ticks = len(rig.node.states), rig.loop.books.ticks
    rig.wake_at(rig.now + 1_000_000_000)
    assert (len(rig.node.states), rig.loop.books.ticks) == (count, ticks)
    assert all(np.isfinite(s.q).all() and np.isfinite(s.v).all() for s in rig.node.states)
    assert rig.node.states[-1].t < ticks * rig.period * 1e-9
