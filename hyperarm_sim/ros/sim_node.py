# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The simulator node ``hyperarm_sim``: steps the arm PDE and publishes it as sensor messages.

Wiring only. The loop's logic (free run, lockstep, watchdog, the actuator limit, start
gating) is :class:`hyperarm_sim.loop.sim_loop.SimLoop`, free of ROS. The command callback
only decodes and stores; the loop thread's deadline steps and publishes
(:mod:`hyperarm_sim.ros.loop_thread`), through the writers of
:mod:`hyperarm_sim.ros.sim_writers`. Parameters, ``~/reset`` and diagnostics stay on this
node's executor; one lock keeps them and the loop thread off the loop at the same time.
"""

from dataclasses import replace
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from hyperarm_sim.config.loop_settings import LoopSettings
from hyperarm_sim.config.params import defaults, plant_params, SimSettings
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import (COMMAND, DIAGNOSTICS, EVENT_QOS, LOOP_QOS, SIM_LOOP_STATUS,
                                    SIM_NODE, status_name)
from hyperarm_sim.loop.sim_loop import SimLoop
from hyperarm_sim.physics.grid import Grid
from hyperarm_sim.physics.model import ArmModel
from hyperarm_sim.physics.stepper import VerletStepper
from hyperarm_sim.ros.loop_thread import LoopThread
from hyperarm_sim.ros.node_support import (checked_parameters, declare_schema, diagnostic_status,
                                           lean_publisher, parameter_value, run_node)
from hyperarm_sim.ros.sim_writers import SimWriters
from hyperarm_sim.wire.cdr_columns import LayoutError, wrench_stamped_layout
from hyperarm_sim.wire.raw_message import RawReader, read_stamp_ns
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_srvs.srv import Trigger

LIVE = {'safe_moment': SimLoop.set_safe_moment, 'command_timeout': SimLoop.set_command_timeout,
        'stop_after': SimLoop.set_stop_after, 'stale_commands': SimLoop.set_stale_commands}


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
        command = self.loop.subscribe(WrenchStamped, COMMAND, LOOP_QOS, self._on_command)
        self.writers = SimWriters(self, self.loop, model, self.lockstep, command)
        self._diag_pub = lean_publisher(self, DiagnosticArray, DIAGNOSTICS, EVENT_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)

        self._command_reader = RawReader(wrench_stamped_layout)
        self._lock = threading.Lock()
        self.sim = SimLoop(stepper, SimSettings.from_values(values), settings, self.writers,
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

    # --- the executor --------------------------------------------------------------------
    def _check_parameters(self, params) -> SetParametersResult:
        """Refuse what the loop would refuse, here: the post-set callback must not raise."""
        result = checked_parameters(params)
        if result.successful:
            try:
                replace(self.sim.settings, **{p.name: parameter_value(p) for p in params
                                              if p.name in LIVE})
            except ParameterError as err:
                return SetParametersResult(successful=False, reason=str(err))
        return result

    def _apply_parameters(self, params) -> None:
        with self._lock:
            for param in params:
                if param.name in LIVE:
                    LIVE[param.name](self.sim, parameter_value(param))
        self.loop.wake()  # command_timeout moves the lockstep deadline

    def _on_reset(self, _request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            self.sim.reset(time.monotonic_ns())
        self.loop.wake()  # a diverged or finished loop was waiting without a deadline
        response.success, response.message = True, 'reset to the initial state at t = 0'
        self.get_logger().info(response.message)
        return response

    def _publish_diagnostics(self) -> None:
        with self._lock:
            report = self.sim.report(time.monotonic_ns())
        level, message, values = report.diagnostics()  # the percentiles, off the lock
        # More than one writer on the command topic: commands from both reach the arm.
        writers = sorted(f'{w.node_namespace.rstrip("/")}/{w.node_name}' for w in
                         self.get_publishers_info_by_topic(self.resolve_topic_name(COMMAND)))
        values['command_publishers'] = str(len(writers))
        values['publish_waits'] = str(self.writers.publish_waits)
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
