# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The simulator node ``hyperarm_sim``: steps the arm PDE and publishes it as sensor messages.

State, applied moment, backbone, /clock and the command go through the control loop's own
thread (:mod:`hyperarm_sim.ros.loop_thread`) as raw CDR (:mod:`hyperarm_sim.wire.raw_message`);
parameters, ``~/reset`` and diagnostics stay on this node's executor. Free run: the loop
steps the physics in real time at each control period's deadline under the latest command,
which the command handler only stores. Lockstep: the node owns /clock and takes one control
period as soon as the command answering the current state arrives, so a run is
deterministic. The backbone goes out with the first state of every ``backbone_period`` of
simulated time, from the loop: a timer of its own on the executor would hold the
interpreter lock against the loop 20 times a second. All physics lives in the ROS-free
core.
"""

import math
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, WrenchStamped
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.loop.loop_stats import LoopStats
from hyperarm_sim.params import arm_params, defaults, SIM_NODE, SimSettings
from hyperarm_sim.physics.grid import Grid
from hyperarm_sim.physics.kinematics import backbone, bending_moment
from hyperarm_sim.physics.model import ArmModel
from hyperarm_sim.physics.stepper import VerletStepper
from hyperarm_sim.ros.loop_thread import LoopThread
from hyperarm_sim.ros.node_support import (declare_schema, lean_publisher, parameter_value,
                                           run_node, stamp_of)
from hyperarm_sim.wire.cdr_columns import (joint_state_layout, LayoutError, marker_points_layout,
                                           wrench_stamped_layout)
from hyperarm_sim.wire.raw_message import RawMessage, RawReader, read_stamp_ns
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker

LOOP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.BEST_EFFORT)
"""
State, moment and command, and every subscription to them: sensor-style best effort.

A best-effort reader matches any writer. Measured with bench/bench_loop.py against
RELIABLE on this machine: free-run latency p50 1.47 ms against 2.25 ms, p99 6.8 against
12.8 ms. In lockstep a lost state or command costs one command_timeout: the state goes out
again.
"""

LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""
The simulator's writers in lockstep: reliable and transient-local, a second deep.

A reliable reader (a recorder, a test) sees every state of a deterministic run even if it
lags by up to 1000 states (a keep-last writer overwrites what is not yet acknowledged, and
with depth 10 a recorder busy for 10 ms lost states), and one that joins late, even after
the run has finished, still gets the last thousand.
"""

MAX_CATCH_UP_S = 1.0
"""Free run steps at most this much simulated time in one deadline; more is dropped."""

START_POLL_NS = 10_000_000
"""How often the loop looks for its readers before the run starts [ns]."""

BASE_FRAME = 'hyperarm_base'
TIP_FRAME = 'hyperarm_tip'


class SimNode(Node):
    """Steps the arm and publishes state, tendon moment, backbone, diagnostics and /clock."""

    NODE_NAME = SIM_NODE

    def __init__(self, **kwargs) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        values = defaults()
        values.update(declare_schema(self, SIM_NODE))
        arm = arm_params(values)
        self.model = ArmModel(arm, Grid(arm.length, values['grid.nodes']))
        self.stepper = VerletStepper(self.model, values['dt'])  # the CFL rule first
        self.settings = SimSettings.from_values(values)
        self.lockstep: bool = values['lockstep']
        self.tau_limit: float = values['tau_limit']
        self.safe_moment: float = values['safe_moment']
        self.command_timeout: float = values['command_timeout']
        self.stop_after: float = values['stop_after']
        if values['wait_for_subscribers'] < 0:
            raise ParameterError('wait_for_subscribers', 'must be >= 0',
                                 values['wait_for_subscribers'])
        self.wait_for_subscribers = max(values['wait_for_subscribers'], int(self.lockstep))
        self.start_on_answer: bool = values['start_on_answer']
        self.period_ns = round(self.settings.control_period * 1e9)
        self.backbone_every = max(1, round(values['backbone_period']
                                           / self.settings.control_period))
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._lock = threading.Lock()  # the loop thread against ~/reset and the slow timers
        self.loop = LoopThread(self)
        writer_qos = LOCKSTEP_QOS if self.lockstep else LOOP_QOS
        self._state_pub = self.loop.publisher(JointState, '/hyperarm/state', writer_qos)
        self._moment_pub = self.loop.publisher(WrenchStamped, '/hyperarm/tendon_moment',
                                               writer_qos)
        self._clock_pub = self.loop.publisher(Clock, '/clock', 10) if self.lockstep else None
        self._command_sub = self.loop.subscribe(
            WrenchStamped, '/hyperarm/tendon_moment_cmd', LOOP_QOS, self._on_command)
        self._backbone_pub = self.loop.publisher(Marker, '/hyperarm/backbone', 10)
        self._diag_pub = lean_publisher(self, DiagnosticArray, '/diagnostics', 10)
        self.create_service(Trigger, '~/reset', self._on_reset)

        self._state_msg = RawMessage(serialize_message(self._state_template()),
                                     joint_state_layout)
        self._moment_msg = RawMessage(serialize_message(
            WrenchStamped(header=Header(frame_id=TIP_FRAME))), wrench_stamped_layout)
        self._command_reader = RawReader(wrench_stamped_layout)
        self._marker = RawMessage(serialize_message(self._marker_template()),
                                  marker_points_layout)
        self._marker_points = self._marker.fields['points'].reshape(-1, 3)
        self._restart()
        # The first call compiles the kernel or loads it from numba's cache, 0.1 s or more:
        # in the loop's first period that stalled the loop past command_timeout.
        self.stepper.hold(self.settings.initial_state(self.model.grid), 1,
                          self.settings.steps_per_tick, self.safe_moment)

        self.create_timer(values['diagnostics_period'], self._publish_diagnostics)
        self.loop.start(self._next_deadline_ns, self._on_deadline)
        self.get_logger().info(
            f'{self.model.nodes} nodes, dt {self.settings.dt:g} s, control period '
            f'{self.settings.control_period:g} s, CFL {self.stepper.cfl_number:.3f}, '
            f'{"lockstep" if self.lockstep else "free run"}')

    def _state_template(self) -> JointState:
        zeros = np.zeros(self.model.nodes)
        return JointState(name=[f's_{i:03d}' for i in range(self.model.nodes)],
                          position=zeros, velocity=zeros, effort=zeros)

    # --- state -------------------------------------------------------------------------
    def _restart(self) -> None:
        self.state = self.settings.initial_state(self.model.grid)
        self.ticks = 0
        self._next_backbone_tick = 0
        self.applied = self.safe_moment
        self.command: float | None = None
        self.command_received_ns = 0
        self.awaited_ns: int | None = None
        self.answer: float | None = None
        self.diverged = False
        self.finished = False
        self.stats = LoopStats()
        self.overruns = self.dropped = self.clamped = 0
        self.watchdog_events = 0
        self.watchdog_active = False
        self.retries = 0
        self._last_publish_ns = 0
        self._start_ns = time.monotonic_ns()
        self._finished_ns = 0
        self._started = False  # the first state goes out once its readers are there

    @property
    def stamp_now_ns(self) -> int:
        """Stamp of the current state: sim time in lockstep, the node clock in free run."""
        if self.lockstep:
            return self.ticks * self.period_ns
        return self.get_clock().now().nanoseconds

    # --- inputs --------------------------------------------------------------------------
    def _on_command(self, data: bytes, _info: dict) -> None:
        received_ns = time.monotonic_ns()
        try:
            tau = float(self._command_reader.fields(data)['torque_z'][0])
        except (LayoutError, KeyError):
            self._drop('an undecodable tendon moment command')
            return
        if not math.isfinite(tau):
            self._drop('a non-finite tendon moment command')
            return
        answered = read_stamp_ns(data)
        with self._lock:
            self.stats.answered(answered, received_ns)
            self.command, self.command_received_ns = tau, received_ns
            if self.lockstep and answered == self.awaited_ns:
                self.answer = tau
                self._step_lockstep()

    def _drop(self, what: str) -> None:
        self.dropped += 1
        self.get_logger().warn(f'dropped {what}; the last good one stays',
                               throttle_duration_sec=1.0)

    def _check_parameters(self, params) -> SetParametersResult:
        for param in params:
            try:
                value = parameter_value(param)
            except KeyError:
                continue  # not ours: leave it to whoever declared it
            except ParameterError as err:
                return SetParametersResult(successful=False, reason=str(err))
            if param.name == 'tau_limit' and not value > 0.0:
                return SetParametersResult(successful=False, reason='tau_limit: must be > 0')
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params) -> None:
        for param in params:
            if param.name in ('tau_limit', 'safe_moment', 'command_timeout', 'stop_after'):
                setattr(self, param.name, float(param.value))
        self.loop.wake()  # command_timeout moves the lockstep deadline

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        with self._lock:
            self._restart()
        self.loop.wake()  # a diverged or finished loop was waiting without a deadline
        response.success = True
        response.message = 'reset to the initial state at t = 0'
        self.get_logger().info(response.message)
        return response

    # --- stepping ------------------------------------------------------------------------
    def _moment_to_apply(self, now_ns: int) -> float:
        stale = self.command is None or \
            now_ns - self.command_received_ns > self.command_timeout * 1e9
        if stale != self.watchdog_active:
            self.watchdog_active = stale
            if stale and self.command is not None:  # commands came, then stopped
                self.watchdog_events += 1
                self.get_logger().warn(
                    f'no fresh command for {self.command_timeout:g} s: holding the safe '
                    f'moment {self.safe_moment:g} N m')
        return self._clamp(self.safe_moment if stale else self.command)

    def _clamp(self, tau: float) -> float:
        if abs(tau) > self.tau_limit:
            self.clamped += 1
            return math.copysign(self.tau_limit, tau)
        return tau

    def _advance(self, ticks: int, tau: float) -> None:
        step = self.stepper.hold(self.state, ticks, self.settings.steps_per_tick, tau)
        self.ticks += step.ticks
        self.applied = tau
        if step.diverged:
            self.diverged = True
            self.get_logger().error(
                f'the arm diverged at t = {self.state.t:.4g} s: stepping stopped, call '
                f'~/reset to restart')
        if self.stop_after > 0.0 and self.state.t >= self.stop_after - 1e-12:
            self.finished = True
            self._finished_ns = time.monotonic_ns()
            self.get_logger().info(f'finished at t = {self.state.t:.6g} s after {self.ticks} '
                                   f'control periods in {self._wall_s():.3f} s wall')

    def _next_deadline_ns(self) -> int | None:
        if self.diverged or self.finished:
            return None
        if not self._started:
            return time.monotonic_ns() + START_POLL_NS
        if self.lockstep:  # the time to send the unanswered state again
            return self._last_publish_ns + round(self.command_timeout * 1e9)
        return self._start_ns + (self.ticks + 1) * self.period_ns

    def _on_deadline(self) -> None:
        with self._lock:
            if self.lockstep:
                self._lockstep_watchdog()
            else:
                self._step_free_run()

    def _readers_present(self) -> bool:
        return self._state_pub.get_subscription_count() >= self.wait_for_subscribers

    def _step_free_run(self) -> None:
        if self.diverged or self.finished:
            return
        now = time.monotonic_ns()
        if not self._started:
            if not self._readers_present():
                return
            if self.start_on_answer and not self.stats.answered_count:
                # The writer sees a reader before the reader knows the writer, and a best
                # effort state sent in between is lost: offer the initial state until a
                # command answers it, then start the clock.
                self._publish_state(self.stamp_now_ns)
                return
            self._started, self._start_ns = True, now
        due = (now - self._start_ns) // self.period_ns - self.ticks
        if due <= 0:
            return
        most = max(1, round(MAX_CATCH_UP_S * 1e9 / self.period_ns))
        if due > 1:
            self.overruns += due - 1
        if due > most:
            self._start_ns += (due - most) * self.period_ns  # drop what cannot be caught up
            due = most
        if self.stop_after > 0.0:
            due = min(due, max(1, round((self.stop_after - self.state.t) * 1e9
                                        / self.period_ns)))
        self._advance(due, self._moment_to_apply(now))
        if not self.diverged:
            self._publish_state(self.stamp_now_ns)

    def _step_lockstep(self) -> None:
        if self.answer is None or self.diverged or self.finished:
            return
        tau, self.answer = self._clamp(self.answer), None
        self._advance(1, tau)
        if not self.diverged:
            self._publish_state(self.stamp_now_ns)

    def _lockstep_watchdog(self) -> None:
        """Start once the loop is connected; re-send a state that went unanswered."""
        if self.diverged or self.finished:
            return
        if not self._started:
            if self._readers_present() and self._command_sub.get_publisher_count():
                self._started = True
                self._start_ns = time.monotonic_ns()
                self._publish_state(self.stamp_now_ns)
            return
        if time.monotonic_ns() - self._last_publish_ns >= self.command_timeout * 1e9:
            self.retries += 1
            self._publish_state(self.stamp_now_ns)

    # --- outputs -------------------------------------------------------------------------
    def _publish_state(self, stamp: int) -> None:
        state, moment = self._state_msg, self._moment_msg
        state.set_stamp_ns(stamp)
        state.fields['position'][:] = self.state.q
        state.fields['velocity'][:] = self.state.v
        state.fields['effort'][:] = bending_moment(self.model, self.state.q, self.applied)
        if self._clock_pub is not None:
            self._clock_pub.publish(Clock(clock=stamp_of(stamp)))
        self.awaited_ns = stamp
        now = time.monotonic_ns()
        self.stats.published(stamp, now)
        self._last_publish_ns = now
        self._state_pub.publish(state.serialized())
        moment.set_stamp_ns(stamp)
        moment.fields['torque_z'][0] = self.applied
        self._moment_pub.publish(moment.serialized())
        if self.ticks >= self._next_backbone_tick:
            self._next_backbone_tick = (self.ticks // self.backbone_every + 1) \
                * self.backbone_every
            self._publish_backbone(stamp)

    def _wall_s(self) -> float:
        """Wall time since the loop started stepping (lockstep: since it connected)."""
        end = self._finished_ns or time.monotonic_ns()
        return (end - self._start_ns) * 1e-9

    def _marker_template(self) -> Marker:
        marker = Marker(ns='hyperarm', id=0, type=Marker.LINE_STRIP, action=Marker.ADD,
                        points=[Point() for _ in range(self.model.nodes)])
        marker.header.frame_id = BASE_FRAME
        marker.pose.orientation.w = 1.0
        marker.scale.x = 0.01 * self.model.arm.length
        marker.color.r, marker.color.g, marker.color.b, marker.color.a = 0.1, 0.6, 0.9, 1.0
        return marker

    def _publish_backbone(self, stamp: int) -> None:
        self._marker_points[:, 0], self._marker_points[:, 2] = backbone(self.model, self.state.q)
        self._marker.set_stamp_ns(stamp)
        self._backbone_pub.publish(self._marker.serialized())

    def _publish_diagnostics(self) -> None:
        p50, p99 = self.stats.percentiles_ms(50, 99)
        if self.diverged:
            level, message = DiagnosticStatus.ERROR, \
                f'diverged at t = {self.state.t:.4g} s; stepping stopped (call ~/reset)'
        elif self.watchdog_active and not self.lockstep:
            level, message = DiagnosticStatus.WARN, \
                f'watchdog: commands stale, holding safe moment {self.safe_moment:g} N m'
        elif self.finished:
            level, message = DiagnosticStatus.OK, f'finished at t = {self.state.t:.6g} s'
        else:
            level, message = DiagnosticStatus.OK, 'running'
        values = {
            'mode': 'lockstep' if self.lockstep else 'free_run',
            'sim_time_s': f'{self.state.t:.9g}',
            'ticks': str(self.ticks),
            'cfl_number': f'{self.stepper.cfl_number:.4f}',
            'applied_moment': f'{self.applied:.9g}',
            'watchdog_active': str(self.watchdog_active).lower(),
            'watchdog_events': str(self.watchdog_events),
            'step_overruns': str(self.overruns),
            'dropped_commands': str(self.dropped),
            'clamped_commands': str(self.clamped),
            'answered_commands': str(self.stats.answered_count),
            'lost_commands': str(self.stats.lost),
            'late_commands': str(self.stats.late),
            'lockstep_retries': str(self.retries),
            'latency_p50_ms': f'{p50:.4f}',
            'latency_p99_ms': f'{p99:.4f}',
            'latency_max_ms': f'{self.stats.max_ms():.4f}',
            'diverged': str(self.diverged).lower(),
            'wall_s': f'{self._wall_s():.6g}',
        }
        status = DiagnosticStatus(level=level, name='hyperarm_sim: loop', message=message,
                                  hardware_id='hyperarm',
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        diag = DiagnosticArray(status=[status])
        diag.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(diag)

    def destroy_node(self) -> None:
        """Stop the loop thread first: it publishes on this node's behalf."""
        self.loop.stop()
        super().destroy_node()


def main(args=None) -> None:
    """Entry point of ``ros2 run hyperarm sim_node``."""
    sys.exit(run_node(SimNode, args))


if __name__ == '__main__':
    main()
