# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The simulator node ``hyperarm_sim``: steps the arm PDE and publishes it as sensor messages.

Wiring only. The loop's logic (free run, lockstep, watchdog, the actuator limit, start
gating) is :class:`hyperarm_sim.loop.sim_loop.SimLoop`, free of ROS. The command callback
only decodes and stores; the loop thread's deadline steps and publishes
(:mod:`hyperarm_sim.ros.loop_thread`). Parameters, ``~/reset`` and diagnostics stay on this
node's executor; one lock keeps them and the loop thread off the loop at the same time.
"""

from dataclasses import replace
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import (BACKBONE, CLOCK, COMMAND, DIAGNOSTICS, EVENT_QOS, LOCKSTEP_QOS,
                                    LOOP_QOS, SIM_LOOP_STATUS, SIM_NODE, STATE, status_name,
                                    TENDON_MOMENT)
from hyperarm_sim.loop.sim_loop import LoopSettings, SimLoop
from hyperarm_sim.params import defaults, plant_params, SimSettings
from hyperarm_sim.physics.grid import Grid
from hyperarm_sim.physics.model import ArmModel
from hyperarm_sim.physics.stepper import ArmState, VerletStepper
from hyperarm_sim.ros.loop_thread import LoopThread
from hyperarm_sim.ros.node_support import (checked_parameters, declare_schema, diagnostic_status,
                                           lean_publisher, run_node, stamp_of)
from hyperarm_sim.ros.sim_messages import SimMessages
from hyperarm_sim.wire.cdr_columns import LayoutError, wrench_stamped_layout
from hyperarm_sim.wire.raw_message import RawReader, read_stamp_ns
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker

LIVE = {'safe_moment': SimLoop.set_safe_moment, 'command_timeout': SimLoop.set_command_timeout,
        'stop_after': SimLoop.set_stop_after}  # set live, and how each reaches the loop


class SimNode(Node):
    """Steps the arm and publishes state, tendon moment, backbone, diagnostics and /clock."""

    NODE_NAME = SIM_NODE

    def __init__(self, **kwargs) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        values = defaults()
        values.update(declare_schema(self, SIM_NODE))
        arm = plant_params(values)  # the simulated arm: arm.* with the plant.* overrides
        model = ArmModel(arm, Grid(arm.length, values['grid.nodes']))
        stepper = VerletStepper(model, values['dt'])  # the CFL rule first
        settings = LoopSettings.from_values(values)
        self.lockstep = settings.lockstep
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.loop = LoopThread(self)
        writer_qos = LOCKSTEP_QOS if self.lockstep else LOOP_QOS
        self._state_pub = self.loop.publisher(JointState, STATE, writer_qos)
        self._moment_pub = self.loop.publisher(WrenchStamped, TENDON_MOMENT, writer_qos)
        self._backbone_pub = self.loop.publisher(Marker, BACKBONE, EVENT_QOS)
        self._clock_pub = self.loop.publisher(Clock, CLOCK, EVENT_QOS) if self.lockstep \
            else None
        self._command_sub = self.loop.subscribe(WrenchStamped, COMMAND, LOOP_QOS,
                                                self._on_command)
        self._diag_pub = lean_publisher(self, DiagnosticArray, DIAGNOSTICS, EVENT_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)

        self._messages = SimMessages(model)
        self._command_reader = RawReader(wrench_stamped_layout)
        self._lock = threading.Lock()
        self.sim = SimLoop(stepper, SimSettings.from_values(values), settings, self,
                           lambda: self.get_clock().now().nanoseconds, time.monotonic_ns())
        self.create_timer(values['diagnostics_period'], self._publish_diagnostics)
        self.loop.start(self._next_deadline_ns, self._on_deadline)
        self.get_logger().info(
            f'{model.nodes} nodes, dt {stepper.dt:g} s, control period '
            f'{values["control_period"]:g} s, CFL {stepper.cfl_number:.3f}, '
            f'{"lockstep" if self.lockstep else "free run"}')

    # --- the loop thread -----------------------------------------------------------------
    def _on_command(self, data: bytes, _info: dict) -> None:
        now = time.monotonic_ns()
        try:
            tau = float(self._command_reader.fields(data)['torque_z'][0])
            stamp = read_stamp_ns(data)
        except (LayoutError, KeyError):
            tau, stamp = None, 0
        with self._lock:
            self.sim.on_command(tau, stamp, now)

    def _next_deadline_ns(self) -> int | None:
        with self._lock:
            return self.sim.next_deadline_ns(time.monotonic_ns())

    def _on_deadline(self) -> None:
        with self._lock:
            self.sim.on_deadline(time.monotonic_ns())

    # --- SimOutputs, called by the loop under the lock -----------------------------------
    def publish_state(self, stamp_ns: int, state: ArmState, applied: float) -> int:
        """Send the state, then the moment applied to it, and /clock in lockstep."""
        if self._clock_pub is not None:
            self._clock_pub.publish(Clock(clock=stamp_of(stamp_ns)))
        data = self._messages.state(stamp_ns, state.q, state.v, applied)
        sent_ns = time.monotonic_ns()
        self._state_pub.publish(data)
        self._moment_pub.publish(self._messages.moment(stamp_ns, applied))
        return sent_ns

    def publish_backbone(self, stamp_ns: int, state: ArmState) -> None:
        """Send the backbone marker."""
        self._backbone_pub.publish(self._messages.backbone(stamp_ns, state.q))

    def state_readers(self) -> int:
        """Count the readers of the state."""
        return self._state_pub.get_subscription_count()

    def command_writers(self) -> int:
        """Count the writers of the command."""
        return self._command_sub.get_publisher_count()

    def every_output_read(self) -> bool:
        """Whether state, moment, backbone and /clock each have a reader."""
        writers = [self._state_pub, self._moment_pub, self._backbone_pub, self._clock_pub]
        return all(w.get_subscription_count() for w in writers if w is not None)

    def log(self, level: str, text: str) -> None:
        """Log through this node's logger."""
        logger = self.get_logger()  # rclpy keys severity by call site: one line each
        if level == 'error':
            logger.error(text)
        elif level == 'warn':
            logger.warning(text)
        else:
            logger.info(text)

    # --- the executor --------------------------------------------------------------------
    def _check_parameters(self, params) -> SetParametersResult:
        """Refuse what the loop would refuse, here: the post-set callback must not raise."""
        result = checked_parameters(params)
        if result.successful:
            try:
                replace(self.sim.settings, **{p.name: float(p.value) for p in params
                                              if p.name in LIVE})
            except ParameterError as err:
                return SetParametersResult(successful=False, reason=str(err))
        return result

    def _apply_parameters(self, params) -> None:
        with self._lock:
            for param in params:
                if param.name in LIVE:
                    LIVE[param.name](self.sim, float(param.value))
        self.loop.wake()  # command_timeout moves the lockstep deadline

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        with self._lock:
            self.sim.reset(time.monotonic_ns())
        self.loop.wake()  # a diverged or finished loop was waiting without a deadline
        response.success, response.message = True, 'reset to the initial state at t = 0'
        self.get_logger().info(response.message)
        return response

    def _publish_diagnostics(self) -> None:
        with self._lock:
            level, message, values = self.sim.diagnostics(time.monotonic_ns())
        # More than one writer on the command topic: commands from both reach the arm.
        writers = sorted(f'{w.node_namespace.rstrip("/")}/{w.node_name}' for w in
                         self.get_publishers_info_by_topic(self._command_sub.topic_name))
        values['command_publishers'] = str(len(writers))
        values['command_publisher_nodes'] = ' '.join(writers)
        if len(writers) > 1 and level == 'OK':
            level, message = 'WARN', f'{len(writers)} publishers on the command topic: ' \
                f'{", ".join(writers)}'
        diag = DiagnosticArray(status=[diagnostic_status(
            level, status_name(self.get_name(), SIM_LOOP_STATUS), message, values)])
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
