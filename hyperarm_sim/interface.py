# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The interface contract of hyperarm's ROS graph: names, QoS, frames and status names.

Every topic name is relative, so that it resolves in the node's namespace: in the root
namespace ``hyperarm/state`` is ``/hyperarm/state`` (the names of ``DESIGN.md``), and under
``-r __ns:=/arm2`` it is ``/arm2/hyperarm/state``, so that two arms can share a domain.
``diagnostics`` and ``clock`` move with the namespace too: a namespaced arm's
``/arm2/clock`` is remapped to ``/clock`` only when other nodes should run on its time.

QoS is described here without rclpy (:class:`QosSpec`), so that the ROS-free records can
use the same contract; :func:`hyperarm_sim.ros.node_support.qos_profile` builds the profile.
"""

from dataclasses import dataclass

# --- nodes ------------------------------------------------------------------------------
SIM_NODE = 'hyperarm_sim'
CONTROLLER_NODE = 'hyperarm_controller'
RECORDER_NODE = 'hyperarm_recorder'
ANALYSIS_NODE = 'hyperarm_analysis'
VIEW_NODE = 'hyperarm_view'
"""The Foxglove WebSocket server of ``hyperarm view`` (docs/FOXGLOVE.md)."""

# --- topics (relative) ------------------------------------------------------------------
STATE = 'hyperarm/state'
"""sensor_msgs/JointState: q [rad], q_t [rad/s] and EI q_s [N m] at each grid node."""
TENDON_MOMENT = 'hyperarm/tendon_moment'
"""geometry_msgs/WrenchStamped: torque.z = the tip moment actually applied [N m]."""
BACKBONE = 'hyperarm/backbone'
"""visualization_msgs/Marker: the backbone as a LINE_STRIP."""
COMMAND = 'hyperarm/tendon_moment_cmd'
"""geometry_msgs/WrenchStamped: the controller's command, stamped as the state it answers."""
TRACKING = 'hyperarm/tracking'
"""std_msgs/Float64MultiArray: :data:`TRACKING_FIELDS`, in that order."""
DIAGNOSTICS = 'diagnostics'
CLOCK = 'clock'
PARAMETER_EVENTS = '/parameter_events'
"""rclpy's own, absolute: it does not move with a namespace."""

RECORDED_TOPICS = (STATE, TENDON_MOMENT, COMMAND, TRACKING, BACKBONE, DIAGNOSTICS, CLOCK,
                   PARAMETER_EVENTS)
"""What the recorder records by default, resolved in its own namespace."""

TRACKING_FIELDS = ('y', 'y_d', 'e', 'e_dot', 'V', 'tau', 't')
"""Order of the tracking vector; t is the answered state's stamp [s] (the type has no header)."""

# --- frames -----------------------------------------------------------------------------
BASE_FRAME = 'hyperarm_base'
TIP_FRAME = 'hyperarm_tip'
JOINT_NAME_FORMAT = 's_{:03d}'
"""JointState names, one per grid node from the base."""

# --- diagnostics status names (prefixed with the publishing node's name) ----------------
SIM_LOOP_STATUS = 'loop'
GAIN_STATUS = 'gain conditions'
GRAVITY_STATUS = 'gravity bound'
CONTROLLER_LOOP_STATUS = 'control loop'


def status_name(node_name: str, status: str) -> str:
    """Name a diagnostic status as diagnostic_updater does: ``node: status``."""
    return f'{node_name}: {status}'


def is_status(name: str, status: str) -> bool:
    """Whether a status called ``name`` is a ``status`` of any node (a renamed one too)."""
    return name.endswith(f': {status}')


def join_namespace(namespace: str, relative: str) -> str:
    """Resolve a relative ``relative`` name in ``namespace``, as rcl does without remaps."""
    if relative.startswith('/'):
        return relative
    return f'{namespace.rstrip("/")}/{relative}'


# --- QoS --------------------------------------------------------------------------------
@dataclass(frozen=True)
class QosSpec:
    """
    A QoS profile as the contract states it: history, reliability, durability.

    ``keep_all`` is KEEP_ALL history: a reliable writer keeps every sample until each
    reliable reader has acknowledged it, a reader keeps it until it is taken. ``depth`` is
    then passed on but bounds nothing; the DDS resource limits do.
    """

    depth: int
    reliable: bool
    transient_local: bool = False
    keep_all: bool = False


LOOP_QOS = QosSpec(depth=10, reliable=False)
"""
State, moment and command, and every subscription to them: sensor-style best effort.

A best-effort reader matches any writer, and a lost state costs one period instead of a
retransmission that would arrive too late to matter. ``ros2 topic echo`` and rosbag2 adapt
to it; a default (reliable) subscription does not match it.
"""

LOCKSTEP_QOS = QosSpec(depth=1000, reliable=True, transient_local=True, keep_all=True)
"""
The simulator's state and moment writers in lockstep: reliable, transient-local, keep all.

A reliable reader (a recorder, a test) sees every state of a deterministic run: a writer
whose reliable reader falls behind waits for it instead of overwriting what that reader
has not acknowledged. With Fast DDS (rmw_fastrtps sets neither resource limits nor
max_blocking_time, so Fast DDS's defaults hold) the writer holds up to
``resource_limits.max_samples`` = 5000 samples; a publish on a full history waits for the
oldest one's acknowledgement for ``reliability.max_blocking_time`` = 100 ms, then sends
nothing and fails (rmw returns RMW_RET_ERROR, "cannot publish data", and rclpy's
``publish`` raises ``RCLError``, "Failed to publish"), holding the GIL while it waits. Only a
reliable reader that stops acknowledging fills it: one whose process stopped, or a
KEEP_ALL reader (the recorder) that stops taking, once 5000 samples wait in it and the
writer holds the 5000 it refused. A keep-last reader acknowledges what it overwrites. A
reader that joins late, even after the run, gets what the history holds: the last 5000
states.
"""

LOCKSTEP_CLOCK_QOS = QosSpec(depth=1000, reliable=True, keep_all=True)
"""
The simulator's /clock writer in lockstep: reliable and keep all, as the state, so that a
recorder that lags gets every tick; volatile, as /clock is, so any subscription matches it.
"""

EVENT_QOS = QosSpec(depth=10, reliable=True)
"""Backbone, tracking, diagnostics and /clock: rclpy's default profile."""
