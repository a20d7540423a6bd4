# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The analysis node ``hyperarm_analysis``: a run's metrics computed online from its topics.

Run it beside a live loop, or under ``ros2 bag play`` of a recorded run: it gives the numbers
``hyperarm analyze`` gives for the bag, in bounded memory. The 1 kHz topics are taken raw by a
loop thread of their own (:mod:`hyperarm_sim.ros.loop_thread`), as the recorder's are, and
queued; every ``FLUSH_PERIOD_S`` the executor decodes what came, column-wise as a bag is
read, and folds it into the streaming summaries of
:class:`hyperarm_control.records.streaming_run.StreamingAnalysis`, which computes
``analyse``'s metrics (exactly, or to the resolution it reports). Nothing grows with the
run. A report is asked for on ``~/report`` (std_srvs/Trigger, the JSON in the response's
message) and written at shutdown, into ``report``. It covers the current run: a lockstep
``~/reset`` of the simulator starts a new one (``runs`` counts them, ``previous_run`` gives
the one before).

Latency is measured from the source times the messages carry. Live, that is the loop's
latency, as in the bag; under ``ros2 bag play`` it is the player's timing, not the loop's.
"""

from collections import deque
import json
from pathlib import Path
import sys

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from hyperarm_control.records.bag_reader import (COMMAND_TOPIC, DIAGNOSTICS_TOPIC, MOMENT_TOPIC,
                                                 PARAMETER_EVENTS_TOPIC, STATE_TOPIC)
from hyperarm_control.records.run_analysis import AnalysisError
from hyperarm_control.records.streaming_run import StreamingAnalysis
from hyperarm_sim.config.params import defaults, read_params_file, resolve_preset
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import ANALYSIS_NODE
from hyperarm_sim.ros.loop_thread import LoopThread
from hyperarm_sim.ros.node_support import adapted_qos, run_node
from rcl_interfaces.msg import ParameterDescriptor, ParameterEvent
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

DISCOVERY_PERIOD_S = 0.05
"""How often the node looks for the writers of the topics it does not follow yet [s]."""
FLUSH_PERIOD_S = 0.1
"""How often the queued 1 kHz messages are decoded and folded in [s]."""
STAMPED = {STATE_TOPIC: JointState, COMMAND_TOPIC: WrenchStamped, MOMENT_TOPIC: WrenchStamped}


class AnalysisNode(Node):
    """Collects a run's topics and reports its metrics."""

    NODE_NAME = ANALYSIS_NODE

    def __init__(self, **kwargs) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        spec = self.declare_parameter('params_file', '', ParameterDescriptor(
            description="the run's params file or preset name", read_only=True)).value
        self.report_path = self.declare_parameter('report', '', ParameterDescriptor(
            description='write the final report (JSON) here at shutdown', read_only=True)).value
        if not spec:
            raise ParameterError('params_file', "is required (the run's params file or preset)")
        self.values = defaults()
        self.values.update(read_params_file(resolve_preset(spec)))
        self.analysis = StreamingAnalysis(self.values, self.get_namespace())
        self.queued: dict[str, deque] = {topic: deque() for topic in STAMPED}
        """(receive time, source time, bytes) per topic: filled by the loop thread, emptied by
        the executor (a deque's ends are thread-safe)."""
        self.loop = LoopThread(self)
        self._unfollowed = dict(STAMPED)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC.lstrip('/'),
                                 self._event_keeper(DIAGNOSTICS_TOPIC), 100)
        self.create_subscription(ParameterEvent, PARAMETER_EVENTS_TOPIC,
                                 self._event_keeper(PARAMETER_EVENTS_TOPIC), 1000)
        self.create_service(Trigger, '~/report', self._on_report)
        self.create_timer(DISCOVERY_PERIOD_S, self._follow)
        self.create_timer(FLUSH_PERIOD_S, self._flush)
        self.loop.start()

    def _follow(self) -> None:
        """Subscribe to each stamped topic once it has a writer, with a QoS that matches it."""
        for topic, cls in list(self._unfollowed.items()):
            relative = topic.lstrip('/')  # so that it moves with a namespace
            writers = self.get_publishers_info_by_topic(self.resolve_topic_name(relative))
            if writers:
                # Keep all, as the recorder does: a reliable writer (lockstep, or a player of
                # a lockstep bag) waits for this node when it lags, rather than it losing
                # states that its metrics need.
                qos = adapted_qos([w.qos_profile for w in writers], keep_all=True)
                self.loop.subscribe(cls, relative, qos, self._keeper(topic))
                del self._unfollowed[topic]

    def _keeper(self, topic: str):
        queue = self.queued[topic]

        def keep(data: bytes, info: dict) -> None:
            queue.append((info['received_timestamp'], info['source_timestamp'], data))
        return keep

    def _event_keeper(self, topic: str):
        def keep(msg, info: dict) -> None:
            self._flush()  # what came before the event is folded in before it
            self.analysis.add_event(topic, info['received_timestamp'], msg)
        return keep

    def _flush(self) -> None:
        """Decode and fold in what the loop thread has queued (on the executor)."""
        for topic, queue in self.queued.items():
            batch = [queue.popleft() for _ in range(len(queue))]
            if batch:
                cls = STAMPED[topic]
                self.analysis.add_messages(topic, batch,
                                           lambda data, cls=cls: deserialize_message(data, cls))

    def report(self) -> dict:
        """Return the current run's metrics so far (AnalysisError if there is none)."""
        self._flush()
        return self.analysis.report()

    def _on_report(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        try:
            response.message = json.dumps(self.report())
            response.success = True
        except AnalysisError as err:
            response.success, response.message = False, str(err)
        return response

    def destroy_node(self) -> None:
        """Stop the loop, then write the final report if asked for one and there is a run."""
        self.loop.stop()
        if self.report_path:
            try:
                Path(self.report_path).write_text(json.dumps(self.report()) + '\n')
            except AnalysisError as err:
                print(f'{self.NODE_NAME}: no report: {err}', file=sys.stderr)
        super().destroy_node()


def main(args=None) -> None:
    """Entry point of ``ros2 run hyperarm analysis_node``."""
    sys.exit(run_node(AnalysisNode, args))


if __name__ == '__main__':
    main()
