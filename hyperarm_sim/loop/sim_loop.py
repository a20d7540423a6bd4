# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The simulator's loop without ROS: when to step, under which moment, and what to publish.

Free run steps the arm at each control period's deadline under the latest command, or the
safe moment once commands go stale (the watchdog). Lockstep steps exactly one control period
when the command answering the awaited state arrives, and sends a state left unanswered for
command_timeout again. Time comes in as arguments (monotonic [ns]); the free-run stamp comes
from an injected clock; output goes to a :class:`SimOutputs` that the node implements. A test
drives the loop on a fake clock exactly as the node's loop thread does: ask
:meth:`SimLoop.next_deadline_ns`, call :meth:`SimLoop.on_deadline` once it has passed, and
hand commands to :meth:`SimLoop.on_command` in between.
"""

from dataclasses import dataclass, field, replace
import math
from typing import Callable, Protocol

from hyperarm_sim.config.loop_settings import (LoopSettings, NS_PER_S, STALE_HOLD, STALE_PAUSE,
                                               START_ON_FIRST_COMMAND)
from hyperarm_sim.config.settings import SimSettings
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.loop.loop_stats import LatencySnapshot, LoopStats
from hyperarm_sim.physics.stepper import ArmState, VerletStepper

MAX_CATCH_UP_S = 1.0
"""Free run steps at most this much simulated time in one deadline; more is dropped."""

START_POLL_NS = 10_000_000
"""How often the loop looks for its readers before the run starts [ns]."""

WINDOW_NEAR = 0.5
"""The watchdog warns that the recovery window nears once this fraction of it has passed."""

DROP_LOG_NS = 1_000_000_000
"""At most one warning about dropped commands per this much time [ns]: a bad controller
can send a thousand a second."""


class SimOutputs(Protocol):
    """What the loop needs from the node: its writers, their readers, and a log."""

    def publish_state(self, stamp_ns: int, state: ArmState, applied: float) -> int | None:
        """
        Send ``state`` (valid during the call only) and the moment applied to it [N m].

        Return the monotonic time [ns] at which the state went out, or None for the time the
        loop was given: a command's latency is counted from there.
        """

    def publish_backbone(self, stamp_ns: int, state: ArmState) -> None:
        """Send the backbone of ``state`` (valid during the call only)."""

    def state_readers(self) -> int:
        """Count the subscriptions matched to the state writer."""

    def every_output_read(self) -> bool:
        """Whether every writer of the simulator has at least one matched subscription."""

    def command_writers(self) -> int:
        """Count the publishers matched to the command subscription."""

    def log(self, level: str, text: str) -> None:
        """Log ``text`` at ``level``: 'info', 'warn' or 'error'."""


@dataclass
class RunBooks:
    """Everything a reset starts afresh: the arm state, the commands and the counts."""

    state: ArmState
    start_ns: int
    """Monotonic time of tick 0; free run moves it forward to drop what it cannot catch up."""
    applied: float
    """Moment applied during the last tick (the safe one before any) [N m]."""
    poll_ns: int
    """When to look for readers next, before the start."""
    stats: LoopStats = field(default_factory=LoopStats)
    ticks: int = 0
    next_backbone_tick: int = 0
    command: float | None = None
    """Latest good command, after the limit [N m]."""
    command_ns: int = 0
    awaited_ns: int | None = None
    """Stamp of the last state sent: the one lockstep waits for."""
    last_publish_ns: int = 0
    started: bool = False
    diverged: bool = False
    finished_ns: int | None = None
    watchdog_active: bool = False
    watchdog_events: int = 0
    overruns: int = 0
    dropped: int = 0
    clamped: int = 0
    retries: int = 0
    drop_log_ns: int | None = None
    open_loop_since: float | None = None
    """Simulated time [s] from which the safe moment has been applied; None while a command is."""
    window_warned: bool = False
    """Whether this open loop has been reported as nearing the recovery window."""
    window_exceeded: bool = False
    """Whether this open loop has outlasted the recovery window."""
    window_exceeded_events: int = 0
    paused: bool = False
    """Whether simulated time stands still because commands are stale (stale_commands pause)."""
    idle_publishes: int = 0
    """States offered again since the last step: before the start, or while paused."""

    def open_loop_s(self) -> float:
        """How long the safe moment has been applied, in simulated time [s]; 0 if it is not."""
        return 0.0 if self.open_loop_since is None else self.state.t - self.open_loop_since

    @property
    def finished(self) -> bool:
        """Whether stop_after was reached."""
        return self.finished_ns is not None


class SimLoop:
    """
    Free run and lockstep over one stepper, its watchdog, and the books the node reports.

    Not thread-safe: the node calls every method under one lock (its loop thread, its reset
    service and its diagnostics timer all reach in).
    """

    books: RunBooks
    """The current run: read it, never write it (a reset replaces it whole)."""

    def __init__(self, stepper: VerletStepper, sim: SimSettings, settings: LoopSettings,
                 outputs: SimOutputs, stamp_clock: Callable[[], int], now_ns: int) -> None:
        if round(sim.control_period * 1e9) != settings.period_ns:
            raise ParameterError('control_period', 'differs between the stepping and the '
                                 f'loop settings ({settings.period_ns} ns)',
                                 sim.control_period)
        self.stepper = stepper
        self.steps_per_tick = sim.steps_per_tick
        self.settings = settings
        self.outputs = outputs
        self.stamp_clock = stamp_clock
        """The free-run state stamp [ns]: the node's clock."""
        self._initial = sim.initial_state(stepper.model.grid)
        # The first call compiles the kernel or loads it from numba's cache, 0.1 s or more:
        # in the loop's first period that stalled the loop past command_timeout.
        stepper.hold(self._initial.copy(), 1, self.steps_per_tick, 0.0)
        self.reset(now_ns)

    # --- control -------------------------------------------------------------------------
    def reset(self, now_ns: int) -> None:
        """Restart at t = 0 from the initial state, with fresh books, waiting for readers."""
        self.books = RunBooks(self._initial.copy(), start_ns=now_ns,
                              applied=self._limit(self.settings.safe_moment), poll_ns=now_ns)

    def set_safe_moment(self, value: float) -> None:
        """Change the moment held while commands are stale [N m]."""
        self.settings = replace(self.settings, safe_moment=value)

    def set_command_timeout(self, value: float) -> None:
        """Change the command timeout [s]; the node asks for the next deadline again."""
        self.settings = replace(self.settings, command_timeout=value)

    def set_stale_commands(self, value: str) -> None:
        """Change what free run does while commands are stale: 'hold' or 'pause'."""
        self.settings = replace(self.settings, stale_commands=value)

    def set_stop_after(self, value: float) -> None:
        """
        Change the simulated time at which stepping stops [s]; 0 runs forever.

        A finished run goes on when the new stop lies beyond it (the node then wakes the
        loop; in lockstep the awaited state goes out again after command_timeout).
        """
        self.settings = replace(self.settings, stop_after=value)
        run, stop = self.books, self.settings.stop_ticks
        if run.finished and (stop == 0 or stop > run.ticks):
            run.finished_ns = None

    @property
    def _starts_on_answer(self) -> bool:
        return not self.settings.lockstep and self.settings.start == START_ON_FIRST_COMMAND

    @property
    def stamp_ns(self) -> int:
        """Stamp of the current state: sim time in lockstep, the injected clock in free run."""
        if self.settings.lockstep:
            return self.books.ticks * self.settings.period_ns
        return self.stamp_clock()

    # --- inputs --------------------------------------------------------------------------
    def on_command(self, tau: float | None, answered_stamp_ns: int, now_ns: int) -> None:
        """
        Take a command received at ``now_ns`` that answers the state ``answered_stamp_ns``.

        None is a message that could not be decoded. It and a non-finite moment are dropped
        and counted; the last good command stays.
        """
        run = self.books
        if tau is None or not math.isfinite(tau):
            run.dropped += 1
            if run.drop_log_ns is None or now_ns - run.drop_log_ns >= DROP_LOG_NS:
                run.drop_log_ns = now_ns
                what = 'an undecodable' if tau is None else 'a non-finite'
                self.outputs.log('warn', f'dropped {what} tendon moment command '
                                 f'({run.dropped} so far); the last good one stays')
            return
        limited = self._limit(tau)
        if limited != tau:
            run.clamped += 1
        answered = run.stats.answered(answered_stamp_ns, now_ns)
        run.command, run.command_ns = limited, now_ns
        if not run.started:
            if answered and self._starts_on_answer:
                self._start(now_ns)  # its reader now knows the writer: nothing is lost
                run.stats.loop_closed()
        elif self.settings.lockstep and answered_stamp_ns == run.awaited_ns \
                and not (run.diverged or run.finished) and not self._stopped(now_ns):
            self._advance(1, limited, now_ns)
            if not run.diverged:
                self._publish(now_ns)

    # --- deadlines -----------------------------------------------------------------------
    def next_deadline_ns(self, now_ns: int) -> int | None:
        """Monotonic time [ns] at which :meth:`on_deadline` is due; None waits for a reset."""
        run = self.books
        if run.diverged or run.finished:
            return None
        if not run.started:
            return run.poll_ns
        if self.settings.lockstep:  # the time to send the unanswered state again
            return run.last_publish_ns + self.settings.timeout_ns
        return run.start_ns + (run.ticks + 1) * self.settings.period_ns

    def on_deadline(self, now_ns: int) -> None:
        """Start once the readers are there; then step (free run) or re-send (lockstep)."""
        run = self.books
        if run.diverged or run.finished:
            return
        if not run.started:
            run.poll_ns = now_ns + START_POLL_NS
            if not self._connected():
                return
            if self.settings.lockstep:
                self._start(now_ns)
                self._publish(now_ns)
                return
            if self._starts_on_answer:
                # The arm is open-loop unstable: time must not run before a controller
                # answers. And a writer sees a reader before the reader knows the writer, so
                # a best-effort state sent in between is lost: offer the initial state every
                # period until a command answers one (on_command then starts the clock).
                run.poll_ns = now_ns + self.settings.period_ns
                self._publish(now_ns, idle=True)
                return
            self._start(now_ns)
        if self.settings.lockstep:
            if now_ns - run.last_publish_ns >= self.settings.timeout_ns:
                run.retries += 1
                self._publish(now_ns)
            return
        self._step_free_run(now_ns)

    def _connected(self) -> bool:
        if self.outputs.state_readers() < self.settings.readers_needed:
            return False
        if self.settings.wait_for_all_readers and not self.outputs.every_output_read():
            return False
        return not self.settings.lockstep or self.outputs.command_writers() >= 1

    def _start(self, now_ns: int) -> None:
        self.books.started, self.books.start_ns = True, now_ns

    def _step_free_run(self, now_ns: int) -> None:
        run, period = self.books, self.settings.period_ns
        due = (now_ns - run.start_ns) // period - run.ticks
        if due <= 0:
            return
        run.overruns += due - 1
        most = max(1, round(MAX_CATCH_UP_S * NS_PER_S / period))
        if due > most:
            run.start_ns += (due - most) * period  # drop what cannot be caught up
            due = most
        if self._stopped(now_ns):
            return
        if self.settings.stop_ticks:
            due = min(due, self.settings.stop_ticks - run.ticks)
        moment = self._moment(now_ns)
        if self._pause(run.watchdog_active and run.command is not None, now_ns):
            run.start_ns += due * period  # simulated time stands still
            self._publish(now_ns, idle=True)  # offered each period, for a controller's return
            return
        self._advance(due, moment, now_ns)
        if not run.diverged:
            self._watch_window()
            self._publish(now_ns)

    def _pause(self, stale: bool, now_ns: int) -> bool:
        """With stale_commands 'pause', whether time stands still now; log each change."""
        run = self.books
        paused = stale and self.settings.stale_commands == STALE_PAUSE
        if paused != run.paused:
            run.paused = paused
            self.outputs.log('warn' if paused else 'info', (
                f'commands stale: simulated time paused at t = {run.state.t:.6g} s until '
                'commands resume') if paused else
                f'commands resumed: simulated time runs on from t = {run.state.t:.6g} s')
        return paused

    def _watch_window(self) -> None:
        """Report an open loop that nears, then outlasts, the arm's recovery window."""
        run, window = self.books, self.settings.recovery_window
        if run.open_loop_since is None or not 0.0 < window < math.inf:
            return
        open_loop = run.open_loop_s()
        if open_loop > window and not run.window_exceeded:
            run.window_exceeded = True
            run.window_exceeded_events += 1
            self.outputs.log('error', f"commands stale for {open_loop:.3g} s, past the arm's "
                             f'recovery window of {window:g} s: the law can probably no '
                             'longer bring the arm back (call ~/reset to restart)')
        elif open_loop > WINDOW_NEAR * window and not run.window_warned:
            run.window_warned = True
            self.outputs.log('warn', f"commands stale for {open_loop:.3g} s: the arm's "
                             f'recovery window of {window:g} s nears')

    def _moment(self, now_ns: int) -> float:
        """Apply the watchdog: the latest command while fresh, else the safe moment."""
        run = self.books
        stale = run.command is None or now_ns - run.command_ns > self.settings.timeout_ns
        if stale != run.watchdog_active:
            run.watchdog_active = stale
            run.open_loop_since = run.state.t if stale else None
            run.window_warned = run.window_exceeded = False
            if stale and run.command is not None:  # commands came, then stopped
                run.watchdog_events += 1
                if self.settings.stale_commands == STALE_HOLD:  # pause logs its own line
                    self.outputs.log('warn', f'no fresh command for '
                                     f'{self.settings.command_timeout:g} s: holding the safe '
                                     f'moment {self._limit(self.settings.safe_moment):g} N m')
        return self._limit(self.settings.safe_moment) if stale else run.command

    def _limit(self, tau: float) -> float:
        """Clip to the actuator limit: every moment the arm gets passes here, and only here."""
        limit = self.settings.tau_limit
        return max(-limit, min(limit, tau))

    def _advance(self, ticks: int, tau: float, now_ns: int) -> None:
        run = self.books
        step = self.stepper.hold(run.state, ticks, self.steps_per_tick, tau)
        run.ticks += step.ticks
        run.applied = tau
        if step.diverged:
            run.diverged = True
            self.outputs.log('error', f'the arm diverged at t = {run.state.t:.4g} s: stepping '
                             'stopped, call ~/reset to restart')
        self._stopped(now_ns)

    def _stopped(self, now_ns: int) -> bool:
        """Finish the run once it has stepped its stop_ticks (also after a lower live stop)."""
        run, stop = self.books, self.settings.stop_ticks
        if stop == 0 or run.ticks < stop:
            return False
        run.finished_ns = now_ns
        self.outputs.log('info', f'finished at t = {run.state.t:.6g} s after {run.ticks} '
                         f'control periods in {self._wall_s(now_ns):.3f} s wall')
        return True

    def _publish(self, now_ns: int, idle: bool = False) -> None:
        """Send the state; ``idle``: the same state again, time standing still."""
        run, every = self.books, self.settings.backbone_every
        stamp = self.stamp_ns
        run.awaited_ns, run.last_publish_ns = stamp, now_ns
        sent_ns = self.outputs.publish_state(stamp, run.state, run.applied)
        run.stats.published(stamp, now_ns if sent_ns is None else sent_ns)
        if idle:  # the backbone keeps its cadence, for a viewer that joins meanwhile
            backbone = run.idle_publishes % every == 0
            run.idle_publishes += 1
        else:
            backbone = run.ticks >= run.next_backbone_tick
            run.idle_publishes = 0
        if backbone:
            run.next_backbone_tick = max(run.next_backbone_tick, (run.ticks // every + 1) * every)
            self.outputs.publish_backbone(stamp, run.state)

    # --- report --------------------------------------------------------------------------
    def _wall_s(self, now_ns: int) -> float:
        """Wall time since the loop started stepping (lockstep: since it connected)."""
        run = self.books
        end = now_ns if run.finished_ns is None else run.finished_ns
        return (end - run.start_ns) * 1e-9

    def diagnostics(self, now_ns: int) -> tuple[str, str, dict[str, str]]:
        """Level ('OK', 'WARN' or 'ERROR'), message and key values of the loop's status."""
        return self.report(now_ns).diagnostics()

    def report(self, now_ns: int) -> 'LoopReport':
        """
        Take the status of the loop, all but its latency percentiles.

        Cheap: the node takes it under its loop lock, and the percentiles are computed from
        the latency snapshot afterwards (:meth:`LoopReport.diagnostics`).
        """
        run, settings = self.books, self.settings
        t, open_loop, window = run.state.t, run.open_loop_s(), settings.recovery_window
        of_window = f' of the {window:g} s recovery window' if 0.0 < window < math.inf else ''
        safe = f'{self._limit(settings.safe_moment):g} N m'
        if run.diverged:
            level, message = 'ERROR', f'diverged at t = {t:.4g} s; stepping stopped (call ' \
                '~/reset)'
        elif run.finished:  # nothing is applied any more: the watchdog no longer matters
            level, message = 'OK', f'finished at t = {t:.6g} s'
        elif not run.started:
            level, message = 'OK', ('waiting for a controller: simulated time starts at the '
                                    'first command that answers a state'
                                    if self._connected() and self._starts_on_answer else
                                    'waiting for the readers of its topics')
        elif run.paused:
            level, message = 'WARN', f'paused at t = {t:.6g} s: commands stale, simulated ' \
                'time resumes with the next command'
        elif run.window_exceeded and run.watchdog_active:
            level, message = 'ERROR', f'watchdog: commands stale for {open_loop:.3g} s, past ' \
                f'the {window:g} s recovery window: the arm is probably lost; holding {safe}'
        elif run.watchdog_active and not settings.lockstep:
            nearing = ', nearing it' if run.window_warned else ''
            level, message = 'WARN', f'watchdog: commands stale for {open_loop:.3g} s' \
                f'{of_window}{nearing}; holding safe moment {safe}'
        else:
            level, message = 'OK', 'running'
        stats = run.stats
        values = {
            'mode': 'lockstep' if settings.lockstep else 'free_run',
            'start': settings.start,
            'stale_commands': settings.stale_commands,
            'sim_time_s': f'{t:.9g}',
            'ticks': str(run.ticks),
            'cfl_number': f'{self.stepper.cfl_number:.4f}',
            'applied_moment': f'{run.applied:.9g}',
            'watchdog_active': str(run.watchdog_active).lower(),
            'watchdog_events': str(run.watchdog_events),
            'open_loop_s': f'{open_loop:.6g}',
            'recovery_window_s': f'{window:g}' if window else 'unknown',
            'recovery_window_exceeded': str(run.window_exceeded_events),
            'paused': str(run.paused).lower(),
            'step_overruns': str(run.overruns),
            'dropped_commands': str(run.dropped),
            'clamped_commands': str(run.clamped),
            'answered_commands': str(stats.answered_count),
            'lost_commands': str(stats.lost),
            'late_commands': str(stats.late),
            'lockstep_retries': str(run.retries),
            'diverged': str(run.diverged).lower(),
            'wall_s': f'{self._wall_s(now_ns):.6g}',
        }
        return LoopReport(level, message, values, stats.latencies())


@dataclass(frozen=True)
class LoopReport:
    """The loop's status at one moment, with its latencies still to be summarised."""

    level: str
    message: str
    values: dict[str, str]
    latencies: LatencySnapshot

    def diagnostics(self) -> tuple[str, str, dict[str, str]]:
        """Level, message and key values, the latency percentiles and maximum included."""
        p50, p99 = self.latencies.percentiles_ms(50, 99)
        worst = self.latencies.max_ns * 1e-6 if self.latencies.count else math.nan
        values = dict(self.values, latency_p50_ms=f'{p50:.4f}', latency_p99_ms=f'{p99:.4f}',
                      latency_max_ms=f'{worst:.4f}')
        return self.level, self.message, values
