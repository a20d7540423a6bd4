# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The controller node ``hyperarm_controller``: the boundary PD law (3.3) over DDS.

Wiring only. Each state is decoded from its CDR in place and answered at once by the
ROS-free :class:`~hyperarm_control.law.controller_step.ControllerStep`: the command,
stamped with the state's stamp, and every n-th state the tracking vector. The gain gate and
the reports are :mod:`hyperarm_control.law.controller_report`. k1, k2, tau_d and the
desired shape can be set live; a set that breaks the gain conditions is refused with the
condition and its margin, and the old gains stay.
"""

from concurrent.futures import Future, ThreadPoolExecutor
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from hyperarm_control.law import controller_report as report
from hyperarm_control.law.controller_step import Command, ControllerStep
from hyperarm_control.law.output import OutputFunctional
from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.stability import certify
from hyperarm_sim.config.params import arm_params, defaults, FIELDS
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import (COMMAND, CONTROLLER_LOOP_STATUS, CONTROLLER_NODE, DIAGNOSTICS,
                                    EVENT_QOS, GAIN_STATUS, GRAVITY_STATUS, LOOP_QOS, STATE,
                                    status_name, TIP_FRAME, TRACKING, TRACKING_FIELDS)
from hyperarm_sim.physics.grid import Grid
from hyperarm_sim.physics.model import ArmModel
from hyperarm_sim.ros.loop_thread import LoopThread
from hyperarm_sim.ros.node_support import (declare_schema, diagnostic_status, lean_publisher,
                                           parameter_value, run_node)
from hyperarm_sim.wire.cdr_columns import joint_state_layout, LayoutError, wrench_stamped_layout
from hyperarm_sim.wire.raw_message import RawMessage, RawReader, read_stamp_ns
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension


class ControllerNode(Node):
    """PD law (3.3) on hyperarm/state -> hyperarm/tendon_moment_cmd, with its checks."""

    NODE_NAME = CONTROLLER_NODE

    def __init__(self, **kwargs) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        self.values: dict[str, Any] = defaults()
        self.values.update(declare_schema(self, CONTROLLER_NODE))
        arm = arm_params(self.values)
        self.model = ArmModel(arm, Grid(arm.length, self.values['grid.nodes']))
        self.output = OutputFunctional(self.model.grid)
        law = report.proposed_law(self.model, self.output, self.values)
        for failure in report.gate_failures(self.model, law):
            self.get_logger().warn(f'gain condition broken (enforcement off): {failure}')
        self.certificate = certify(self.model, law)
        self.step = ControllerStep(self.model, law, self.certificate.weights,
                                   self.values['tracking_every'])
        self._background = ThreadPoolExecutor(max_workers=1, thread_name_prefix='certify')
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.loop = LoopThread(self)
        self._command_pub = self.loop.publisher(WrenchStamped, COMMAND, LOOP_QOS)
        self._tracking_pub = self.loop.publisher(Float64MultiArray, TRACKING, EVENT_QOS)
        self.loop.subscribe(JointState, STATE, LOOP_QOS, self._on_state)
        self._diag_pub = lean_publisher(self, DiagnosticArray, DIAGNOSTICS, EVENT_QOS)

        self._last_state_ns = 0
        self._state_reader = RawReader(joint_state_layout)
        self._command = RawMessage(serialize_message(
            WrenchStamped(header=Header(frame_id=TIP_FRAME))), wrench_stamped_layout)
        self._tracking = Float64MultiArray()
        self._tracking.layout.dim = [MultiArrayDimension(
            label=','.join(TRACKING_FIELDS), size=len(TRACKING_FIELDS),
            stride=len(TRACKING_FIELDS))]
        self.create_timer(self.values['diagnostics_period'], self._publish_diagnostics)
        self.loop.start()
        self._log_certificate(self.certificate)

    # --- the loop thread -----------------------------------------------------------------
    def _on_state(self, data: bytes, _info: dict) -> None:
        self._last_state_ns = time.monotonic_ns()
        try:
            fields = self._state_reader.fields(data)
        except LayoutError as err:
            answer = self.step.reject(f'state that is not a JointState ({err})')
        else:
            answer = self.step.on_state(fields['position'], fields['velocity'],
                                        read_stamp_ns(data))
        if not isinstance(answer, Command):
            self.get_logger().warn(f'rejected a {answer.reason}; no command sent for it',
                                   throttle_duration_sec=1.0)
            return
        self._command.copy_stamp(data)
        self._command.fields['torque_z'][0] = answer.tau
        self._command_pub.publish(self._command.serialized())
        if answer.tracking is not None:
            self._tracking.data = answer.tracking.tolist()
            self._tracking_pub.publish(self._tracking)

    # --- parameters ----------------------------------------------------------------------
    def _check_parameters(self, params) -> SetParametersResult:
        proposed = dict(self.values)
        try:
            proposed.update({p.name: parameter_value(p) for p in params if p.name in FIELDS})
            if any(p.name in report.LAW_PARAMETERS for p in params):
                report.proposed_law(self.model, self.output, proposed)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params) -> None:
        changed = [p for p in params if p.name in FIELDS]
        self.values.update({p.name: parameter_value(p) for p in changed})
        if not any(p.name in report.LAW_PARAMETERS for p in changed):
            return
        law = PDLaw.from_values(self.model.arm, self.output, self.values)
        for failure in report.gate_failures(self.model, law):
            self.get_logger().warn(f'gain condition broken (enforcement off): {failure}')
        self.step.law = law  # one reference swap: the loop thread takes the new law whole
        self.get_logger().info(f'law updated: k1 {law.gains.k1:g}, k2 {law.gains.k2:g}, '
                               f'tau_d {law.gains.tau_d:g}')

        def certified(future: Future) -> None:  # the full certificate takes ~0.5 s
            if future.exception() is not None:
                self.get_logger().error(f'no certificate for the new law: '
                                        f'{future.exception()}')
            elif law is self.step.law:
                self.certificate = future.result()
                self.step.weights = self.certificate.weights
                self._log_certificate(self.certificate)
        self._background.submit(certify, self.model, law).add_done_callback(certified)

    def _log_certificate(self, certificate) -> None:
        """Log the law's certificate: at WARN when the full closed loop is not certified."""
        gains = self.step.law.gains
        text = (f'k1 {gains.k1:g}, k2 {gains.k2:g}; full closed loop '
                f'{"certified stable" if certificate.stable else "NOT certified stable"} '
                f'(spectral abscissa {certificate.spectrum.abscissa:+.4g} 1/s)')
        if certificate.stable:
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    # --- diagnostics ---------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        name = self.get_name()
        reports = {
            GAIN_STATUS: report.gain_report(self.model, self.step.law, self.certificate,
                                            self.values['enforce_gain_conditions']),
            GRAVITY_STATUS: report.gravity_report(self.model, self.step),
            CONTROLLER_LOOP_STATUS: report.loop_report(
                self.step, (time.monotonic_ns() - self._last_state_ns) * 1e-9
                if self._last_state_ns else None, self.values['diagnostics_period'])}
        diag = DiagnosticArray(status=[diagnostic_status(level, status_name(name, status),
                                                         message, values)
                                       for status, (level, message, values) in reports.items()])
        diag.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(diag)

    def destroy_node(self) -> None:
        """Stop the loop thread and the certificate worker too."""
        self.loop.stop()
        self._background.shutdown(wait=False, cancel_futures=True)
        super().destroy_node()


def main(args=None) -> None:
    """Entry point of ``ros2 run hyperarm controller_node``."""
    sys.exit(run_node(ControllerNode, args))


if __name__ == '__main__':
    main()
