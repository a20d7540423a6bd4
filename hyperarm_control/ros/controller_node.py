# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The controller node ``hyperarm_controller``: the boundary PD law (3.3) over DDS.

Each state message is checked, then answered at once from the ROS-free core: the command,
stamped with the state's stamp, and the tracking vector. State, command and tracking go
through the control loop's own thread (:mod:`hyperarm_sim.ros.loop_thread`) as raw CDR, read and
written in place (:mod:`hyperarm_sim.wire.raw_message`); parameters and diagnostics stay on this
node's executor. k1, k2, tau_d and the desired shape can be changed live; a change that
breaks the gain conditions is rejected with the condition and its margin.
"""

from concurrent.futures import Future, ThreadPoolExecutor
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from hyperarm_control.law.lyapunov import lyapunov
from hyperarm_control.law.output import OutputFunctional
from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.stability import Certificate, certify, live_gain_conditions
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.params import arm_params, CONTROLLER_NODE, defaults, FIELDS
from hyperarm_sim.physics.grid import Grid
from hyperarm_sim.physics.model import ArmModel
from hyperarm_sim.ros.loop_thread import LoopThread
from hyperarm_sim.ros.node_support import declare_schema, lean_publisher, parameter_value, run_node
from hyperarm_sim.ros.sim_node import LOOP_QOS, TIP_FRAME
from hyperarm_sim.wire.cdr_columns import joint_state_layout, LayoutError, wrench_stamped_layout
from hyperarm_sim.wire.raw_message import RawMessage, RawReader, read_stamp_ns
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension

TRACKING_FIELDS = ('y', 'y_d', 'e', 'e_dot', 'V', 'tau', 't')
"""Order of /hyperarm/tracking's data, t being the answered state's stamp [s] (the message
type has no header); its layout's one dimension carries these labels."""

LAW_PARAMETERS = ('k1', 'k2', 'tau_d', 'tau_limit', 'desired.amplitude', 'desired.wavenumber')


class ControllerNode(Node):
    """PD law (3.3) on /hyperarm/state -> /hyperarm/tendon_moment_cmd, with its checks."""

    NODE_NAME = CONTROLLER_NODE

    def __init__(self, **kwargs) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        self.values: dict[str, Any] = defaults()
        self.values.update(declare_schema(self, CONTROLLER_NODE))
        arm = arm_params(self.values)
        self.model = ArmModel(arm, Grid(arm.length, self.values['grid.nodes']))
        self.output = OutputFunctional(self.model.grid)
        self.law = PDLaw.from_values(arm, self.output, self.values)
        self._refuse_broken_gains(self.law)
        self.certificate: Certificate = certify(self.model, self.law)
        self._background = ThreadPoolExecutor(max_workers=1, thread_name_prefix='certify')
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.loop = LoopThread(self)
        self._command_pub = self.loop.publisher(WrenchStamped, '/hyperarm/tendon_moment_cmd',
                                                LOOP_QOS)
        self._tracking_pub = self.loop.publisher(Float64MultiArray, '/hyperarm/tracking', 10)
        self.loop.subscribe(JointState, '/hyperarm/state', LOOP_QOS, self._on_state)
        self._diag_pub = lean_publisher(self, DiagnosticArray, '/diagnostics', 10)

        self._last_q: np.ndarray | None = None
        self.states = self.rejected = self.commands = 0
        self._tracking_every = max(1, self.values['tracking_every'])
        self._state_reader = RawReader(joint_state_layout)
        self._command = RawMessage(serialize_message(
            WrenchStamped(header=Header(frame_id=TIP_FRAME))), wrench_stamped_layout)
        self._tracking = Float64MultiArray()
        self._tracking.layout.dim = [MultiArrayDimension(
            label=','.join(TRACKING_FIELDS), size=len(TRACKING_FIELDS),
            stride=len(TRACKING_FIELDS))]
        self.create_timer(self.values['diagnostics_period'], self._publish_diagnostics)
        self.loop.start()
        self.get_logger().info(
            f'k1 {self.law.gains.k1:g}, k2 {self.law.gains.k2:g}; full closed loop '
            f'{"certified stable" if self.certificate.stable else "NOT certified stable"} '
            f'(spectral abscissa {self.certificate.spectrum.abscissa:+.4g} 1/s)')

    # --- gains ---------------------------------------------------------------------------
    def _gate_failures(self, law: PDLaw) -> list[str]:
        return [f'{c.name} {c.equation}: margin {c.margin:+.6g}'
                for c in live_gain_conditions(self.model, law) if not c.holds]

    def _refuse_broken_gains(self, law: PDLaw) -> None:
        failures = self._gate_failures(law)
        if failures and self.values['enforce_gain_conditions']:
            raise ParameterError('k1, k2', 'break the gain conditions: ' + '; '.join(failures))
        for failure in failures:
            self.get_logger().warn(f'gain condition broken (enforcement off): {failure}')

    def _check_parameters(self, params) -> SetParametersResult:
        proposed = dict(self.values)
        for param in params:
            if param.name not in FIELDS:
                continue  # not ours: leave it to whoever declared it
            try:
                proposed[param.name] = parameter_value(param)
            except ParameterError as err:
                return SetParametersResult(successful=False, reason=str(err))
        if not any(p.name in LAW_PARAMETERS for p in params):
            return SetParametersResult(successful=True)
        try:
            law = PDLaw.from_values(self.model.arm, self.output, proposed)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        failures = self._gate_failures(law)
        if failures and proposed['enforce_gain_conditions']:
            return SetParametersResult(
                successful=False, reason='rejected, the old gains stay: ' + '; '.join(failures))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params) -> None:
        changed = [p for p in params if p.name in FIELDS]
        for param in changed:
            self.values[param.name] = parameter_value(param)
        if any(p.name in LAW_PARAMETERS for p in changed):
            self.law = PDLaw.from_values(self.model.arm, self.output, self.values)
            for failure in self._gate_failures(self.law):
                self.get_logger().warn(f'gain condition broken (enforcement off): {failure}')
            self.get_logger().info(f'law updated: k1 {self.law.gains.k1:g}, '
                                   f'k2 {self.law.gains.k2:g}, tau_d {self.law.gains.tau_d:g}')
            self._recertify(self.law)

    def _recertify(self, law: PDLaw) -> None:
        """Recompute the full certificate off the control thread; it takes ~0.5 s."""
        def done(future: Future) -> None:
            if law is self.law and future.exception() is None:
                self.certificate = future.result()
        self._background.submit(certify, self.model, law).add_done_callback(done)

    # --- loop ----------------------------------------------------------------------------
    def _on_state(self, data: bytes, _info: dict) -> None:
        self.states += 1
        try:
            fields = self._state_reader.fields(data)
        except LayoutError as err:
            self._reject(f'state that is not a JointState ({err})')
            return
        q, v, nodes = fields['position'], fields['velocity'], self.model.nodes
        if q.size != nodes or v.size != nodes:
            self._reject(f'state with {q.size} positions and {v.size} velocities; the arm '
                         f'has {nodes} nodes')
            return
        if not (np.isfinite(q).all() and np.isfinite(v).all()):
            self._reject('state with non-finite values')
            return
        self._answer(q, v, data)

    def _reject(self, why: str) -> None:
        self.rejected += 1
        self.get_logger().warn(f'rejected a {why}; no command sent for it',
                               throttle_duration_sec=1.0)

    def _answer(self, q: np.ndarray, v: np.ndarray, state: bytes) -> None:
        law = self.law
        tau = law(q, v)
        self._command.copy_stamp(state)
        self._command.fields['torque_z'][0] = tau
        self._command_pub.publish(self._command.serialized())
        self.commands += 1
        self._last_q = q
        if (self.commands - 1) % self._tracking_every:  # states 0, n, 2n, ...
            return
        e = float(law.error(q))
        e_dot = float(self.output(v))
        e_ddot = float(self.output(self.model.acceleration(q, v, tau)))
        weights = self.certificate.weights
        v_lyap = float(lyapunov(weights, self.model.arm.inertia_density, e, e_dot, e_ddot))
        t = read_stamp_ns(state) * 1e-9
        self._tracking.data = [e + law.y_desired, law.y_desired, e, e_dot, v_lyap, tau, t]
        self._tracking_pub.publish(self._tracking)

    # --- diagnostics ---------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        cert, law = self.certificate, self.law
        gate = live_gain_conditions(self.model, law)
        enforce = self.values['enforce_gain_conditions']
        broken = [c.name for c in gate if not c.holds]
        if broken and not enforce:
            level, message = DiagnosticStatus.WARN, \
                f'enforcement off and gain conditions broken: {", ".join(broken)}'
        elif not cert.stable:
            level, message = DiagnosticStatus.WARN, \
                f'full closed loop NOT certified stable (spectral abscissa ' \
                f'{cert.spectrum.abscissa:+.4g} 1/s, {cert.spectrum.unstable_modes} unstable)'
        else:
            level, message = DiagnosticStatus.OK, \
                f'certified stable (spectral abscissa {cert.spectrum.abscissa:+.4g} 1/s)'
        values = {'k1': law.gains.k1, 'k2': law.gains.k2, 'tau_d': law.gains.tau_d,
                  'enforce_gain_conditions': str(enforce).lower()}
        values.update({f'{c.name} [{c.equation}]': f'{c.margin:+.6g}'
                       for c in cert.conditions})
        eq = cert.equilibrium
        values.update({
            'spectral_abscissa': f'{cert.spectrum.abscissa:+.6g}',
            'unstable_modes': cert.spectrum.unstable_modes,
            'certified_stable': str(cert.stable).lower(),
            'error_decay_rate': f'{cert.error.rate:+.6g}',
            'q_d_interior_residual': f'{eq.interior_l2:.6g}',
            'q_d_tip_mismatch': f'{eq.tip_moment:+.6g}',
            'predicted_final_e': f'{eq.closed_loop_final_e:+.6g}',
        })
        gains_status = self._status(level, 'hyperarm_controller: gain conditions', message,
                                    values)
        ratio = self._gravity_ratio()
        eta = self.model.gravity.eta
        gravity_level = DiagnosticStatus.WARN if ratio > eta * (1 + 1e-9) else \
            DiagnosticStatus.OK
        gravity = self._status(
            gravity_level, 'hyperarm_controller: gravity bound',
            f'||h(q)|| / ||q|| = {ratio:.4g} against eta = {eta:.4g} (2.4)',
            {'observed_ratio': f'{ratio:.6g}', 'eta': f'{eta:.6g}',
             'model': self.model.gravity.name})
        loop = self._status(
            DiagnosticStatus.WARN if self.rejected else DiagnosticStatus.OK,
            'hyperarm_controller: loop', f'{self.commands} commands, {self.rejected} states '
            'rejected', {'states': self.states, 'rejected_states': self.rejected,
                         'commands': self.commands})
        diag = DiagnosticArray(status=[gains_status, gravity, loop])
        diag.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(diag)

    def _gravity_ratio(self) -> float:
        q = self._last_q
        if q is None:
            return 0.0
        size = float(self.model.grid.norm(q))
        return float(self.model.grid.norm(self.model.gravity.load(q))) / size if size else 0.0

    @staticmethod
    def _status(level, name: str, message: str, values: dict) -> DiagnosticStatus:
        return DiagnosticStatus(level=level, name=name, message=message, hardware_id='hyperarm',
                                values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])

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
