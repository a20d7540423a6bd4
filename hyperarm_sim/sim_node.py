# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The simulator node ``hyperarm_sim``: steps the arm PDE and publishes it as sensor messages.

Free run: a timer at the control period steps the physics in real time under the latest
command, which the subscription callback only stores. Lockstep: the node owns /clock and
takes one control period as soon as the command answering the current state arrives, so a
run is deterministic; that step runs in the command callback, because waking a separate
handler costs one more executor iteration (about 0.3 ms here) per step. All physics lives
in the ROS-free core.
"""

import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, WrenchStamped
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.grid import Grid
from hyperarm_sim.kinematics import backbone, bending_moment
from hyperarm_sim.loop_stats import LoopStats
from hyperarm_sim.model import ArmModel
from hyperarm_sim.params import arm_params, defaults, SIM_NODE, SimSettings
from hyperarm_sim.ros_support import (declare_schema, doubles, lean_publisher,
                                      parameter_value, run_node, stamp_ns, stamp_of)
from hyperarm_sim.stepper import VerletStepper
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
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
"""Free run steps at most this much simulated time in one timer call; more is dropped."""

BASE_FRAME = 'hyperarm_base'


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
        self.period_ns = round(self.settings.control_period * 1e9)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        writer_qos = LOCKSTEP_QOS if self.lockstep else LOOP_QOS
        self._state_pub = lean_publisher(self, JointState, '/hyperarm/state', writer_qos)
        self._moment_pub = lean_publisher(self, WrenchStamped, '/hyperarm/tendon_moment',
                                          writer_qos)
        self._backbone_pub = lean_publisher(self, Marker, '/hyperarm/backbone', 10)
        self._diag_pub = lean_publisher(self, DiagnosticArray, '/diagnostics', 10)
        self._clock_pub = lean_publisher(self, Clock, '/clock', 10) if self.lockstep else None
        self._command_sub = self.create_subscription(
            WrenchStamped, '/hyperarm/tendon_moment_cmd', self._on_command, LOOP_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)

        self._state_msg = JointState(name=[f's_{i:03d}' for i in range(self.model.nodes)])
        self._moment_msg = WrenchStamped()
        self._moment_msg.header.frame_id = 'hyperarm_tip'
        self._marker = self._make_marker()
        self._restart()

        if self.lockstep:
            self.create_timer(self.command_timeout, self._lockstep_watchdog)
        else:
            self.create_timer(self.settings.control_period, self._step_free_run)
        self.create_timer(values['backbone_period'], self._publish_backbone)
        self.create_timer(values['diagnostics_period'], self._publish_diagnostics)
        self.get_logger().info(
            f'{self.model.nodes} nodes, dt {self.settings.dt:g} s, control period '
            f'{self.settings.control_period:g} s, CFL {self.stepper.cfl_number:.3f}, '
            f'{"lockstep" if self.lockstep else "free run"}')

    # --- state -------------------------------------------------------------------------
    def _restart(self) -> None:
        self.state = self.settings.initial_state(self.model.grid)
        self.ticks = 0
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
    def _on_command(self, msg: WrenchStamped) -> None:
        tau = msg.wrench.torque.z
        now = time.monotonic_ns()
        if not math.isfinite(tau):
            self.dropped += 1
            self.get_logger().warn('dropped a non-finite tendon moment command; the last good '
                                   'one stays', throttle_duration_sec=1.0)
            return
        answered = stamp_ns(msg.header.stamp)
        self.stats.answered(answered, now)
        self.command, self.command_received_ns = tau, now
        if self.lockstep and answered == self.awaited_ns:
            self.answer = tau
            self._step_lockstep()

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

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        self._restart()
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

    def _readers_present(self) -> bool:
        return self._state_pub.get_subscription_count() >= self.wait_for_subscribers

    def _step_free_run(self) -> None:
        if self.diverged or self.finished:
            return
        now = time.monotonic_ns()
        if not self._started:
            if not self._readers_present():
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
        if time.monotonic_ns() - self._last_publish_ns > self.command_timeout * 1e9:
            self.retries += 1
            self._publish_state(self.stamp_now_ns)

    # --- outputs -------------------------------------------------------------------------
    def _publish_state(self, stamp: int) -> None:
        header_stamp = stamp_of(stamp)
        msg = self._state_msg
        msg.header.stamp = header_stamp
        msg.position = doubles(self.state.q)
        msg.velocity = doubles(self.state.v)
        msg.effort = doubles(bending_moment(self.model, self.state.q, self.applied))
        if self._clock_pub is not None:
            self._clock_pub.publish(Clock(clock=header_stamp))
        self.awaited_ns = stamp
        now = time.monotonic_ns()
        self.stats.published(stamp, now)
        self._last_publish_ns = now
        self._state_pub.publish(msg)
        self._moment_msg.header.stamp = header_stamp
        self._moment_msg.wrench.torque.z = float(self.applied)
        self._moment_pub.publish(self._moment_msg)

    def _wall_s(self) -> float:
        """Wall time since the loop started stepping (lockstep: since it connected)."""
        end = self._finished_ns or time.monotonic_ns()
        return (end - self._start_ns) * 1e-9

    def _make_marker(self) -> Marker:
        marker = Marker(ns='hyperarm', id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
        marker.header.frame_id = BASE_FRAME
        marker.pose.orientation.w = 1.0
        marker.scale.x = 0.01 * self.model.arm.length
        marker.color.r, marker.color.g, marker.color.b, marker.color.a = 0.1, 0.6, 0.9, 1.0
        return marker

    def _publish_backbone(self) -> None:
        x, z = backbone(self.model, self.state.q)
        self._marker.header.stamp = stamp_of(self.stamp_now_ns)
        self._marker.points = [Point(x=float(a), y=0.0, z=float(b)) for a, b in zip(x, z)]
        self._backbone_pub.publish(self._marker)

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
            'dropped_nonfinite_commands': str(self.dropped),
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


def main(args=None) -> None:
    """Entry point of ``ros2 run hyperarm sim_node``."""
    sys.exit(run_node(SimNode, args))


if __name__ == '__main__':
    main()
