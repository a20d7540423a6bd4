# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Hostile input to the ROS-free core, fuzzed with hypothesis: it is refused, never obeyed.

Each test drives the core exactly as the nodes do, on inputs that hypothesis builds:

* commands: real WrenchStamped CDR with any torque.z (NaN, inf, 1e308, subnormals), stamp
  and frame_id, then truncated, extended, overwritten, or plain random bytes. They decode to
  their own torque and stamp or raise LayoutError, whatever the reader saw before;
* states: JointState CDR of 0..300 positions and velocities of any value, mangled the same
  way. The controller answers each with a finite command within tau_limit, or a Rejection
  with its reason;
* the simulator's loop, free run and lockstep, under a few hundred ticks of such commands
  and of live parameter changes: the moment it applies is finite and within tau_limit, every
  state it sends is finite, and each bad command is dropped and counted;
* live parameter sets of every type and size, as rclpy's descriptor check lets them through
  to the nodes' callbacks (node_support's own functions), coupled changes of k1, k2, tau_d
  and the desired shape included: a refused set leaves the old values and law in force and
  its reason names the parameter; an accepted one never makes a post-set callback raise.
  An integer value passes rclpy's range check (it checks doubles only): the nodes check
  the descriptor's limits themselves, and a property holds them to it;
* params files written from generated documents and from hand-picked YAML traps, and
  ``--set`` overrides: read, or refused with a one-line ParameterError that names the entry.

Every test runs with ``derandomize=True`` and no example database: its examples come from a
seed derived from the test itself, so every run tries the same inputs and a failure
reproduces exactly (until the test, hypothesis or Python changes). Hypothesis still keeps a
cache in .hypothesis/, which it git-ignores itself.
"""

from dataclasses import dataclass, replace
import math
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from hyperarm_control.law import controller_report as report
from hyperarm_control.law.controller_step import Command, ControllerStep, Rejection
from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import certify, live_gain_conditions, LyapunovWeights
from hyperarm_sim.config.loop_settings import LoopSettings
from hyperarm_sim.config.params import (coerce, defaults, FIELDS, node_section, params_text,
                                        parse_override, read_params_file, shown)
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import TRACKING_FIELDS
from hyperarm_sim.loop.sim_loop import SimLoop
from hyperarm_sim.physics.stepper import ArmState
from hyperarm_sim.ros.node_support import checked_parameters, descriptor, parameter_value
from hyperarm_sim.ros.sim_node import LIVE
from hyperarm_sim.wire.cdr_columns import (ENCAPSULATION, joint_state_layout, LayoutError,
                                           wrench_stamped_layout)
from hyperarm_sim.wire.raw_message import RawReader, read_stamp_ns, stamp_bytes
from hypothesis import event, given, settings, strategies as st
from hypothesis.extra import numpy as hnp
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
import yaml

FUZZ = settings(deadline=None, derandomize=True, database=None)
"""Reproducible: the same examples on every run, none replayed from a database."""

START = 7_000_000_000
"""Monotonic time of the loop's construction [ns]."""
TICKS = 300
"""Control periods each loop example runs for, unless it diverges first."""
NODES = 101
"""Grid nodes of the stable preset."""
INT64 = (-2 ** 63, 2 ** 63 - 1)
"""The range of a ROS integer parameter."""

# --- values ------------------------------------------------------------------------------
EXTREMES = (math.nan, math.inf, -math.inf, 1e308, -1e308, 1.7976931348623157e308,
            -1.7976931348623157e308, 5e-324, -5e-324, 1.1125369292536007e-308, 0.0, -0.0,
            18.85, -18.85, 18.850000000000001, 1e6, -1e6)
HOSTILE_FLOATS = st.one_of(st.floats(), st.sampled_from(EXTREMES), st.floats(-40.0, 40.0))
"""Every float, with NaN, infinities, the float range's edges, subnormals and the limit."""
ROS_VALUES = st.one_of(
    HOSTILE_FLOATS, st.integers(*INT64), st.sampled_from((0, 1, -1, 61, 10 ** 7, *INT64)),
    st.text(max_size=6), st.booleans(), st.none(),
    *(st.lists(element, max_size=3) for element in (
        st.floats(), st.integers(*INT64), st.text(max_size=3), st.booleans(),
        st.binary(min_size=1, max_size=1))))
"""What ``ros2 param set`` can send: double, integer, string, bool, unset and the arrays."""


def descriptor_refuses(param: Parameter) -> bool:
    """
    Whether rclpy refuses ``param`` before any callback of the node sees it.

    As rclpy's Node._apply_descriptor does for these dynamically typed parameters: a double
    outside the FloatingPointRange (PARAM_REL_TOL of an end counts as in) is refused, any
    other type passes to the callbacks unchecked.
    """
    field = FIELDS.get(param.name)
    if field is None or param.type_ != Parameter.Type.DOUBLE:
        return False
    ranges = descriptor(field).floating_point_range
    if not ranges:
        return False
    low, high = sorted((ranges[0].from_value, ranges[0].to_value))
    if any(math.isclose(param.value, end, rel_tol=Node.PARAM_REL_TOL) for end in (low, high)):
        return False
    return not low < param.value < high


# --- messages ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Wire:
    """Bytes on the wire and, for an intact message, what they must decode to."""

    data: bytes
    expected: Any = None
    """(torque_z, stamp_ns), (position, velocity, stamp_ns), or None if mangled."""


STAMPS = st.tuples(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 2 ** 32 - 1))
FRAMES = st.text(st.characters(codec='utf-8'), max_size=24)
"""frame_id: its length shifts every offset after it."""


def header(stamp: tuple[int, int], frame: str) -> Header:
    return Header(stamp=Time(sec=stamp[0], nanosec=stamp[1]), frame_id=frame)


def stamp_ns(stamp: tuple[int, int]) -> int:
    return stamp[0] * 1_000_000_000 + stamp[1]


@st.composite
def intact_commands(draw, torques=HOSTILE_FLOATS) -> Wire:
    """Return a real WrenchStamped's CDR, with torque.z from ``torques``."""
    stamp, tau = draw(STAMPS), draw(torques)
    msg = WrenchStamped(header=header(stamp, draw(FRAMES)))
    msg.wrench.torque.z = tau
    msg.wrench.force.x, msg.wrench.torque.y = draw(HOSTILE_FLOATS), draw(HOSTILE_FLOATS)
    return Wire(serialize_message(msg), (tau, stamp_ns(stamp)))


def state_values(size: int) -> st.SearchStrategy[np.ndarray]:
    """Return arrays of any values, or a smooth shape scaled by one (a state that looks real)."""
    def smooth(amplitudes: st.SearchStrategy[float]) -> st.SearchStrategy[np.ndarray]:
        return st.tuples(amplitudes, st.integers(0, 4)).map(lambda a: _shape(size, *a))
    moderate = st.floats(-10.0, 10.0)
    return st.one_of(hnp.arrays(np.float64, size, elements=HOSTILE_FLOATS),
                     smooth(HOSTILE_FLOATS), hnp.arrays(np.float64, size, elements=moderate),
                     smooth(moderate))


def _shape(size: int, amplitude: float, mode: int) -> np.ndarray:
    with np.errstate(all='ignore'):
        return amplitude * np.cos(mode * np.pi * np.linspace(0.0, 1.0, size))


@st.composite
def intact_states(draw) -> Wire:
    """Return a real JointState's CDR: 0..300 positions and velocities, names, effort."""
    size = draw(st.one_of(st.just(NODES), st.integers(0, 300)))
    other = draw(st.one_of(st.just(size), st.integers(0, 300)))
    q, v = draw(state_values(size)), draw(state_values(other))
    names = draw(st.one_of(st.just([f's_{i:03d}' for i in range(size)]),
                           st.lists(st.text(max_size=6), max_size=4)))
    stamp = draw(STAMPS)
    msg = JointState(header=header(stamp, draw(FRAMES)), name=names, position=q, velocity=v,
                     effort=draw(st.lists(HOSTILE_FLOATS, max_size=3)))
    return Wire(serialize_message(msg), (q, v, stamp_ns(stamp)))


def mangle(draw, wire: Wire) -> Wire:
    """Return ``wire``, or it truncated, extended or overwritten (the header too), or noise."""
    how = draw(st.sampled_from(('intact', 'truncated', 'extended', 'overwritten', 'header',
                                'random', 'random_cdr')))
    data = wire.data
    if how == 'intact':
        return wire
    if how == 'random':
        return Wire(draw(st.binary(max_size=200)))
    if how == 'random_cdr':
        return Wire(ENCAPSULATION + draw(st.binary(max_size=200)))
    if how == 'truncated':
        return Wire(data[:draw(st.integers(0, len(data) - 1))])
    if how == 'extended':
        return Wire(data + draw(st.binary(min_size=1, max_size=64)))
    if how == 'header':  # big-endian CDR, or no CDR at all, at the same length
        return Wire(draw(st.binary(min_size=4, max_size=4)) + data[4:])
    buffer = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        at = draw(st.integers(0, len(buffer) - 1))
        chunk = draw(st.binary(min_size=1, max_size=4))
        buffer[at:at + len(chunk)] = chunk
    return Wire(bytes(buffer))


@st.composite
def mangled(draw, intact: st.SearchStrategy[Wire]) -> Wire:
    """Return a message from ``intact``, mangled or not."""
    return mangle(draw, draw(intact))


@st.composite
def variants(draw, intact: st.SearchStrategy[Wire]) -> list[Wire]:
    """Return one message from ``intact`` and manglings of it: mostly of the same length."""
    wire = draw(intact)
    return [mangle(draw, wire) for _ in range(draw(st.integers(1, 5)))]


def streams(intact: st.SearchStrategy[Wire]) -> st.SearchStrategy[list[Wire]]:
    """Return what one reader receives: unrelated messages, or variants of one message."""
    return st.one_of(st.lists(mangled(intact), min_size=1, max_size=6), variants(intact))


STATES = mangled(intact_states())


def command_of(reader: RawReader, data: bytes) -> tuple[float | None, int]:
    """Decode a command as the simulator node does: (torque_z, stamp), or (None, 0)."""
    try:
        tau = float(reader.fields(data)['torque_z'][0])
        stamp = read_stamp_ns(data)
    except (LayoutError, KeyError):
        tau, stamp = None, 0
    return tau, stamp


def state_of(reader: RawReader, data: bytes) -> tuple[np.ndarray, np.ndarray, int] | str:
    """Decode a state as the controller node does: (q, q_t, stamp), or why not."""
    try:
        fields = reader.fields(data)
    except LayoutError as err:
        return f'state that is not a JointState ({err})'
    return fields['position'], fields['velocity'], read_stamp_ns(data)


def same_bits(a: np.ndarray | float, b: np.ndarray | float) -> bool:
    """Whether two float arrays hold the same bytes: NaN equals NaN, -0.0 differs from 0.0."""
    return np.asarray(a, dtype='<f8').tobytes() == np.asarray(b, dtype='<f8').tobytes()


# --- fixtures ----------------------------------------------------------------------------
@pytest.fixture(scope='module')
def weights(stable: Preset) -> LyapunovWeights:
    """alpha, beta, gamma of the stable preset's certificate."""
    return certify(stable.model, stable.law).weights


# --- decoding ----------------------------------------------------------------------------
@settings(FUZZ, max_examples=200)
@given(streams(intact_commands()))
def test_a_command_decodes_to_its_own_torque_or_is_dropped_whatever_came_before(messages):
    reader = RawReader(wrench_stamped_layout)
    for wire in messages:
        tau, stamp = command_of(reader, wire.data)
        fresh = command_of(RawReader(wrench_stamped_layout), wire.data)
        assert (tau is None) == (fresh[0] is None) and stamp == fresh[1], 'cached layout'
        assert tau is None or same_bits(tau, fresh[0]), 'the cached layout changed the value'
        if wire.expected is not None:
            assert tau is not None and same_bits(tau, wire.expected[0])
            assert stamp == wire.expected[1]


@settings(FUZZ, max_examples=150)
@given(streams(intact_states()))
def test_a_state_decodes_to_its_own_values_or_is_refused_whatever_came_before(messages):
    reader = RawReader(joint_state_layout)
    for wire in messages:
        got = state_of(reader, wire.data)
        fresh = state_of(RawReader(joint_state_layout), wire.data)
        if isinstance(got, str) or isinstance(fresh, str):
            assert isinstance(got, str) and isinstance(fresh, str), \
                'the cached layout changed the answer'
            assert got.startswith('state that is not a JointState (') and '\n' not in got
            continue
        assert all(same_bits(g, f) for g, f in zip(got[:2], fresh[:2])) and got[2] == fresh[2]
        if wire.expected is not None:
            q, v, stamp = wire.expected
            assert same_bits(got[0], q) and same_bits(got[1], v) and got[2] == stamp


# --- the controller ----------------------------------------------------------------------
def assert_bounded(answer: Command | Rejection, limit: float) -> None:
    """Check that a command is finite and within the limit, or a rejection says why."""
    if isinstance(answer, Rejection):
        assert isinstance(answer.reason, str) and answer.reason.strip()
        assert '\n' not in answer.reason
        return
    assert isinstance(answer, Command)
    assert isinstance(answer.tau, float) and math.isfinite(answer.tau)
    assert abs(answer.tau) <= limit
    if answer.tracking is not None:
        assert answer.tracking.shape == (len(TRACKING_FIELDS),)
        assert np.isfinite(answer.tracking).all()


@settings(FUZZ, max_examples=150)
@given(st.lists(st.one_of(STATES, intact_states(), intact_states()), min_size=1, max_size=5))
def test_the_controller_answers_within_the_limit_or_rejects_with_a_reason(
        stable, weights, messages):
    step = ControllerStep(stable.model, stable.law, weights, tracking_every=1)
    reader = RawReader(joint_state_layout)
    limit = stable.law.gains.tau_limit
    for wire in messages:
        decoded = state_of(reader, wire.data)
        answer = step.reject(decoded) if isinstance(decoded, str) else step.on_state(*decoded)
        event('Rejection' if isinstance(answer, Rejection) else
              'saturated Command' if abs(answer.tau) == limit else 'Command')
        assert_bounded(answer, limit)
        if isinstance(decoded, tuple) and decoded[0].size == decoded[1].size == NODES \
                and np.all(np.abs(decoded[0]) < 1e150) and np.all(np.abs(decoded[1]) < 1e150):
            assert isinstance(answer, Command), answer  # no law overflow this far from 1e308
    assert step.states == step.commands + step.rejected == len(messages)


# --- the simulator's loop ----------------------------------------------------------------
class CheckingNode:
    """The node's side of SimOutputs: checks every state and moment as it goes out."""

    def __init__(self, limit: float) -> None:
        self.limit = limit
        self.states = 0
        self.logs: list[tuple[str, str]] = []

    def publish_state(self, stamp_ns: int, state: ArmState, applied: float) -> None:
        assert isinstance(stamp_ns, int)
        assert math.isfinite(applied) and abs(applied) <= self.limit, applied
        assert math.isfinite(state.t) and np.isfinite(state.q).all() \
            and np.isfinite(state.v).all()
        self.states += 1

    def publish_backbone(self, stamp_ns: int, state: ArmState) -> None:
        assert np.isfinite(state.q).all()

    def state_readers(self) -> int:
        return 1

    def every_output_read(self) -> bool:
        return True

    def command_writers(self) -> int:
        return 1

    def log(self, level: str, text: str) -> None:
        assert level in ('info', 'warn', 'error') and text and '\n' not in text
        self.logs.append((level, text))


@dataclass(frozen=True)
class Deliver:
    """A command that arrives ``after_ns`` after the previous event."""

    wire: Wire
    answers_awaited: bool
    """Stamp an intact command with the state the loop awaits (lockstep steps on those)."""
    after_ns: int


@dataclass(frozen=True)
class SetLive:
    """``ros2 param set`` of one of the simulator's live parameters."""

    name: str
    value: Any
    after_ns: int


AFTER_NS = st.one_of(st.integers(0, 2_000_000), st.integers(0, 2_000_000),
                     st.integers(0, 2_000_000), st.integers(0, 400_000_000),
                     st.sampled_from((0, 1_000_000, 100_000_001, 1_500_000_000)))
LOOP_TORQUES = st.one_of(HOSTILE_FLOATS, st.floats(-25.0, 25.0))
EVENTS = st.one_of(
    st.builds(Deliver, mangled(intact_commands(LOOP_TORQUES)), st.booleans(), AFTER_NS),
    st.builds(Deliver, intact_commands(LOOP_TORQUES), st.just(True), AFTER_NS),
    st.builds(Deliver, intact_commands(LOOP_TORQUES), st.just(True), AFTER_NS),
    st.builds(SetLive, st.sampled_from(('safe_moment', 'command_timeout')),
              st.one_of(ROS_VALUES, st.floats(1e-3, 0.5)), AFTER_NS))


class LoopRig:
    """A SimLoop on a fake clock, fed as the simulator node feeds it."""

    def __init__(self, preset: Preset, lockstep: bool, tau_limit: float) -> None:
        settings = LoopSettings.from_values({**preset.values, 'lockstep': lockstep,
                                             'tau_limit': tau_limit})
        self.now = START
        self.node = CheckingNode(tau_limit)
        self.loop = SimLoop(preset.stepper, preset.sim, settings, self.node, lambda: self.now,
                            self.now)
        self.reader = RawReader(wrench_stamped_layout)
        self.law = preset.law
        self.dropped = self.clamped = 0

    def serve(self, until_ns: int) -> None:
        """Serve every deadline up to ``until_ns``, as the loop thread does."""
        while True:
            due = self.loop.next_deadline_ns(self.now)
            if due is None or due > until_ns:
                break
            self.now = max(self.now, due)
            self.loop.on_deadline(self.now)
        self.now = until_ns

    def deliver(self, item: Deliver) -> None:
        """Decode a command as the simulator node does and hand it to the loop."""
        data, awaited = item.wire.data, self.loop.books.awaited_ns
        if item.answers_awaited and item.wire.expected is not None and awaited is not None:
            data = data[:4] + stamp_bytes(awaited) + data[12:]
        tau, stamp = command_of(self.reader, data)
        if tau is None or not math.isfinite(tau):
            self.dropped += 1
        elif abs(tau) > self.loop.settings.tau_limit:
            self.clamped += 1
        self.loop.on_command(tau, stamp, self.now)

    def answer(self) -> None:
        """Answer the last state sent with the real law, one control period later."""
        self.serve(self.now + self.loop.settings.period_ns)
        books = self.loop.books
        if books.awaited_ns is not None:
            self.loop.on_command(self.law(books.state.q, books.state.v), books.awaited_ns,
                                 self.now)

    def set_live(self, item: SetLive) -> None:
        """Set a live parameter as the simulator node does: rclpy, on-set, then post-set."""
        param, before = Parameter(item.name, value=item.value), self.loop.settings
        if descriptor_refuses(param):
            return
        result = checked_parameters([param])
        if not result.successful:
            assert result.reason.startswith(f'{item.name}: ') and '\n' not in result.reason
            return
        LIVE[param.name](self.loop, float(param.value))  # the post-set callback: no raise
        assert self.loop.settings == replace(before, **{item.name: float(param.value)})

    def check_books(self) -> None:
        books, limit = self.loop.books, self.loop.settings.tau_limit
        assert math.isfinite(books.applied) and abs(books.applied) <= limit
        assert books.command is None or abs(books.command) <= limit
        assert np.isfinite(books.state.q).all() and np.isfinite(books.state.v).all()


@pytest.mark.parametrize('tau_limit', [18.85, 1e300], ids=['preset_limit', 'breakable'])
@pytest.mark.parametrize('lockstep', [False, True], ids=['free_run', 'lockstep'])
@settings(FUZZ, max_examples=40)
@given(events=st.lists(EVENTS, min_size=1, max_size=30))
def test_the_loop_applies_only_finite_limited_moments_and_counts_every_bad_command(
        stable, lockstep, tau_limit, events):
    """Run under the preset's limit, and under one so large that a command breaks the arm."""
    rig = LoopRig(stable, lockstep, tau_limit)
    rig.serve(START)
    for k in range(3 * TICKS):  # the events again and again, until TICKS have run
        if rig.loop.books.ticks >= TICKS:
            break
        item = events[k % len(events)]
        rig.serve(rig.now + item.after_ns)
        if isinstance(item, Deliver):
            rig.deliver(item)
        else:
            rig.set_live(item)
        rig.check_books()
        if k % 3 == 2:  # the rogue shares the topic with the real controller, as over DDS
            rig.answer()
            rig.check_books()
    books = rig.loop.books
    event(f'ticks {"< 100" if books.ticks < 100 else "< 300" if books.ticks < TICKS else "300"}'
          f'{", diverged" if books.diverged else ""}{", clamped" if books.clamped else ""}')
    assert (books.dropped, books.clamped) == (rig.dropped, rig.clamped)
    if rig.dropped:
        assert any('dropped' in text for _, text in rig.node.logs)
    if books.diverged:  # stepping stopped, and stays stopped
        count = rig.node.states
        rig.serve(rig.now + 10 * rig.loop.settings.timeout_ns)
        assert rig.node.states == count and rig.loop.next_deadline_ns(rig.now) is None
    level, message, values = rig.loop.diagnostics(rig.now)
    assert level in ('OK', 'WARN', 'ERROR') and message
    assert all(isinstance(v, str) for v in values.values())


# --- live law parameters -----------------------------------------------------------------
LAW_NAMES = report.LAW_PARAMETERS + ('enforce_gain_conditions',)
PLAUSIBLE = {'k1': st.floats(0.0, 60.0), 'k2': st.floats(0.0, 20.0),
             'tau_d': st.floats(-20.0, 20.0), 'desired.amplitude': st.floats(-5.0, 5.0),
             'desired.wavenumber': st.floats(-5.0, 5.0), 'enforce_gain_conditions':
             st.booleans(), 'use_sim_time': st.booleans()}
"""Values near the preset's, so that many sets pass and the next set starts elsewhere."""


def edges(name: str) -> st.SearchStrategy:
    """Return the descriptor's limits and values just past them."""
    field = FIELDS.get(name)
    if field is None or field.low is None:
        return st.nothing()
    return st.sampled_from((field.low, field.high, math.nextafter(field.low, -math.inf),
                            math.nextafter(field.high, math.inf), field.high * 10,
                            int(field.high) + 1, int(field.low) - 1))


def named_values(name: str) -> st.SearchStrategy[tuple[str, Any]]:
    """Return (name, value) pairs: plausible values, the limits, anything ROS can send."""
    return st.tuples(st.just(name), st.one_of(PLAUSIBLE[name], PLAUSIBLE[name], edges(name),
                                              ROS_VALUES))


PARAMETER_SETS = st.lists(
    st.lists(st.sampled_from(LAW_NAMES + ('use_sim_time',)).flatmap(named_values),
             min_size=1, max_size=4, unique_by=lambda pair: pair[0]).map(dict),
    min_size=1, max_size=6)
"""Sets of live parameters, one after another; use_sim_time is not the schema's."""


RCLPY = 'refused by rclpy'
"""The reason :func:`check_set` gives for a set that never reaches the node's callback."""


def check_set(model, output, values: dict, params: list[Parameter]) -> str | None:
    """Return why the controller refuses ``params``, or None: rclpy, then _check_parameters."""
    if any(descriptor_refuses(p) for p in params):
        return RCLPY
    proposed = dict(values)
    try:
        proposed.update({p.name: parameter_value(p) for p in params if p.name in FIELDS})
        if any(p.name in report.LAW_PARAMETERS for p in params):
            report.proposed_law(model, output, proposed)
    except ParameterError as err:
        return str(err)
    return None


@settings(FUZZ, max_examples=100)
@given(sets=PARAMETER_SETS,
       probes=st.lists(st.tuples(state_values(NODES), state_values(NODES)), min_size=1,
                       max_size=3))
def test_a_refused_parameter_set_leaves_the_old_law_and_names_the_parameter(
        stable, weights, sets, probes):
    model, output = stable.model, stable.output
    values = dict(stable.values)
    step = ControllerStep(model, stable.law, weights)
    for changes in sets:
        params = [Parameter(name, value=value) for name, value in changes.items()]
        before, law = dict(values), step.law
        reason = check_set(model, output, values, params)
        event(RCLPY if reason == RCLPY else 'refused: ' + reason.split(': ')[1].split(' (')[0]
              if reason else 'accepted')
        if reason == RCLPY:
            assert values == before and step.law is law
        elif reason is not None:
            assert values == before and step.law is law
            assert reason.strip() and '\n' not in reason
            named = reason.split(': ')[0]
            assert named in changes or (named == 'k1, k2' and 'gain conditions' in reason
                                        and any(n in report.LAW_PARAMETERS for n in changes))
        else:  # the node's _apply_parameters: it must not raise
            applied = {p.name: parameter_value(p) for p in params if p.name in FIELDS}
            assert all(math.isfinite(v) for v in applied.values() if isinstance(v, float))
            values.update(applied)
            if any(n in report.LAW_PARAMETERS for n in applied):
                step.law = PDLaw.from_values(model.arm, output, values)
                if values['enforce_gain_conditions']:
                    assert all(c.holds for c in live_gain_conditions(model, step.law))
        for q, v in probes:
            assert_bounded(step.on_state(q, v, 0), step.law.gains.tau_limit)
        assert step.law.gains.tau_limit == stable.law.gains.tau_limit


RANGED = tuple(sorted(f.name for f in FIELDS.values() if f.live and f.low is not None))
"""The live parameters whose descriptor declares hard limits [low, high]."""


@settings(FUZZ, max_examples=60)
@given(name=st.sampled_from(RANGED),
       value=st.one_of(st.floats(allow_nan=False), st.integers(*INT64)))
def test_a_live_value_the_nodes_take_lies_within_its_descriptor_limits(stable, name, value):
    param = Parameter(name, value=value)
    if name in report.LAW_PARAMETERS:
        taken = check_set(stable.model, stable.output, dict(stable.values), [param]) is None
    else:
        taken = not descriptor_refuses(param) and checked_parameters([param]).successful
    if taken:
        low, high, got = FIELDS[name].low, FIELDS[name].high, parameter_value(param)
        assert low <= got <= high or any(math.isclose(got, end, rel_tol=Node.PARAM_REL_TOL)
                                         for end in (low, high)), (name, value)


# --- params files ------------------------------------------------------------------------
SECTION_KEYS = st.one_of(
    st.sampled_from(('/**', '/**/hyperarm_sim', '/**/hyperarm_controller', 'hyperarm_sim',
                     '/hyperarm_controller', '/**/other_node', 'ros__parameters', '')),
    st.text(max_size=8))
NAMES = st.one_of(st.sampled_from(sorted(FIELDS)), st.sampled_from(
    ('arm', 'desired', 'initial', 'grid', 'ros__parameters', 'k3', 'arm.length.x')),
    st.text(max_size=8), st.integers(-3, 3), st.none(), st.booleans())
YAML_VALUES = st.one_of(
    HOSTILE_FLOATS, st.integers(), st.sampled_from((10 ** 400, -10 ** 400, 2 ** 64)),
    st.text(max_size=8), st.booleans(), st.none(), st.binary(max_size=3),
    st.sampled_from(('.nan', '.inf', '-.inf', 'NaN', 'inf', '1e400', 'true', '0x1F')),
    st.lists(st.floats(), max_size=2))
TREES = st.recursive(YAML_VALUES, lambda inner: st.dictionaries(NAMES, inner, max_size=4),
                     max_leaves=8)
BODIES = st.one_of(st.fixed_dictionaries({'ros__parameters': TREES}), TREES,
                   st.fixed_dictionaries({'ros__parameters': TREES},
                                         optional={'extra': YAML_VALUES}))


@st.composite
def edited_presets(draw) -> dict:
    """Return the defaults as a params file, entries removed, added, retyped or moved."""
    document = yaml.safe_load(params_text(defaults()))
    for _ in range(draw(st.integers(1, 4))):
        key = draw(st.one_of(st.sampled_from(sorted(document)), SECTION_KEYS))
        body = document.setdefault(key, {'ros__parameters': {}})
        if not isinstance(body, dict) or not isinstance(body.get('ros__parameters'), dict):
            continue
        node = body['ros__parameters']
        *groups, leaf = draw(st.one_of(st.sampled_from(sorted(FIELDS)),
                                       st.text(min_size=1, max_size=8))).split('.')
        for group in groups:
            node = node.setdefault(group, {})
            if not isinstance(node, dict):
                break
        else:
            if draw(st.booleans()):
                node.pop(leaf, None)
            else:
                node[leaf] = draw(st.one_of(YAML_VALUES, TREES))
    return document


DOCUMENTS = st.one_of(st.dictionaries(SECTION_KEYS, BODIES, max_size=4), edited_presets(),
                      edited_presets(), edited_presets(),
                      st.one_of(YAML_VALUES, st.lists(YAML_VALUES, max_size=3)))
TRAPS = ('2001-13-45', '!!bool maybe', '!!int x', '!!float x', '!!timestamp x', '&a [*a]',
         '!!python/object/apply:os.system [true]', '*nowhere', '{', '[', '"\\x', '.nan', '.inf',
         '-.inf', '1e400', '1' + '0' * 400, '0o777', '0x', '~', "'", '!!binary "@@"',
         '!!set {a, b}', '!!omap [a: 1]', '!!str', '- 1', '[' * 1000 + ']' * 1000,
         '{a: ' * 300 + '1' + '}' * 300, '\t1', '!!map x')
"""YAML that constructs to something odd, or that PyYAML cannot construct at all."""
WHOLE_TRAPS = ('&a {x: *a}', '/**/hyperarm_controller: &a\n  ros__parameters:\n    desired: *a\n',
               '/**:\n  ros__parameters: &p\n    arm: *p\n', '--- a\n--- b\n', '%YAML 9.9\n---',
               '\ufeff/**: {ros__parameters: {}}', '? [1]\n: 2\n', '')


@st.composite
def trap_texts(draw) -> bytes:
    """Return a params file as raw bytes: a trap at a parameter's place, or on its own."""
    how = draw(st.sampled_from(('value', 'whole', 'bytes')))
    if how == 'bytes':
        return draw(st.binary(max_size=64))
    if how == 'whole':
        return draw(st.sampled_from(WHOLE_TRAPS)).encode()
    section = draw(st.sampled_from(('/**', '/**/hyperarm_sim', '/**/hyperarm_controller')))
    name = draw(st.sampled_from(sorted(FIELDS)))
    trap = draw(st.one_of(st.sampled_from(TRAPS), st.text(max_size=12)))
    return f'{section}:\n  ros__parameters:\n    {name}: {trap}\n'.encode('utf-8', 'replace')


def entries(document: Any) -> set[str]:
    """Every name a refusal may give for ``document``: sections, dotted names, both joined."""
    found: set[str] = set()
    if not isinstance(document, dict):
        return found
    for key, body in document.items():
        section = node_section(str(key))
        found.add(section)
        params = body.get('ros__parameters') if isinstance(body, dict) else None
        stack = [('', params)] if isinstance(params, dict) else []
        while stack:
            prefix, tree = stack.pop()
            for name, value in tree.items():
                dotted = f'{prefix}{name}'
                found.update((shown(dotted), f'{section}.{shown(dotted)}'))
                if isinstance(value, dict):
                    stack.append((dotted + '.', value))
    return found


def read_or_refuse(path) -> dict | ParameterError:
    """Read ``path``: values of the schema, or a one-line ParameterError (nothing else)."""
    try:
        values = read_params_file(path)
    except ParameterError as err:
        text = str(err)
        assert '\n' not in text, text
        assert err.name == str(path) or err.name.startswith(f'{path}: ') or err.name in FIELDS
        return err
    for name, value in values.items():
        assert name in FIELDS
        assert coerce(name, value) is value or coerce(name, value) == value  # nan: unset
    return values


@pytest.fixture(scope='module')
def params_path(tmp_path_factory):
    """One file that every example writes."""
    return tmp_path_factory.mktemp('fuzz') / 'params.yaml'


@settings(FUZZ, max_examples=150)
@given(document=DOCUMENTS)
def test_a_generated_params_file_is_read_or_refused_naming_the_entry(params_path, document):
    params_path.write_text(yaml.safe_dump(document, sort_keys=False))
    got = read_or_refuse(params_path)
    event('read' if isinstance(got, dict) else got.rule.split(' (')[0][:40])
    if isinstance(got, ParameterError):
        named = got.name.removeprefix(f'{params_path}: ')
        if isinstance(document, dict):
            assert named in entries(document), got
        else:
            assert got.name == str(params_path)


@settings(FUZZ, max_examples=100)
@given(text=trap_texts())
def test_a_params_file_of_yaml_traps_is_read_or_refused_in_one_line(params_path, text):
    params_path.write_bytes(text)
    got = read_or_refuse(params_path)
    event('read' if isinstance(got, dict) else got.rule.split(' (')[0][:40])


@settings(FUZZ, max_examples=100)
@given(text=st.one_of(
    st.tuples(st.sampled_from(sorted(FIELDS)), st.one_of(st.sampled_from(TRAPS),
                                                         st.text(max_size=12))).map('='.join),
    st.text(max_size=20)))
def test_a_set_override_is_taken_or_refused_in_one_line(text):
    try:
        name, value = parse_override(text)
    except ParameterError as err:
        assert '\n' not in str(err) and str(err).strip()
        return
    assert coerce(name, value) == value
