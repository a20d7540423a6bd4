# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The recorder node ``hyperarm_recorder``: every hyperarm topic into a rosbag2-layout MCAP bag.

It subscribes to a topic once a publisher of it is seen, with the QoS the publishers offer
(reliable only if every publisher is, transient-local likewise), as ``ros2 bag record`` does,
and writes the serialised messages untouched (``raw=True``), stamped with their receive and
source times and the publisher's sequence number. The parameters of the run's nodes are read
once over their parameter services and stored in the bag, and /parameter_events is recorded,
so a bag describes its own run. Chunks are flushed every ``flush_period``; SIGINT or SIGTERM
finalise the bag. The bag format itself is :mod:`hyperarm_control.records.bag_writer` (ROS-free).

The recorded topics are taken raw by the node's loop thread
(:mod:`hyperarm_sim.ros.loop_thread`), which keeps up with a lockstep run where the executor
did not; discovery, parameter clients and the flush timer stay on the executor, and a lock
keeps both off the bag. Every subscription keeps all, so lockstep's keep-all writers wait
for a recorder that falls behind; a state sent again byte for byte is kept once and counted
(``drop_repeats``). docs/RECORDS.md gives the rules and their reasons.
"""

from datetime import datetime
import functools
import sys
import threading
from typing import Any

from hyperarm_control.records.bag_writer import BagWriteError, BagWriter, stamps_itself
from hyperarm_control.records.sequence_gaps import SequenceGaps
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import (CONTROLLER_NODE, join_namespace, RECORDED_TOPICS,
                                    RECORDER_NODE, SIM_NODE)
from hyperarm_sim.ros.loop_thread import LoopThread
from hyperarm_sim.ros.node_support import (adapted_qos, declare_read_only, message_class,
                                           qos_dict, run_node)
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

DEFAULT_PARAMETER_NODES = [SIM_NODE, CONTROLLER_NODE]
DISCOVERY_PERIOD_S = 0.05


class RecorderNode(Node):
    """Records the configured topics and the run's parameters into one bag."""

    NODE_NAME = RECORDER_NODE

    def __init__(self, **kwargs) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        stamp = datetime.now().strftime('%Y%m%d-%H%M%S')
        declare = functools.partial(declare_read_only, self)
        output = declare('output', f'runs/{stamp}', 'bag directory (created)')
        topics = declare('topics', list(RECORDED_TOPICS),
                         'topics recorded; relative names resolve in this namespace')
        nodes = declare('parameter_nodes', DEFAULT_PARAMETER_NODES,
                        'nodes whose parameters are stored; relative names resolve in this '
                        'namespace')
        flush_period = declare('flush_period', 1.0, 'seconds between chunk flushes (what a '
                               'kill -9 loses at most)')
        self.drop_repeats: bool = declare(
            'drop_repeats', True, 'keep one copy of a stamped message sent again byte for byte '
            'by the one writer of its topic; count the rest (metadata.yaml custom_data)')
        if not (flush_period > 0.0):
            raise ParameterError('flush_period', 'must be > 0', flush_period)
        if not topics or not all(isinstance(t, str) and t for t in topics):
            raise ParameterError('topics', 'must be a non-empty list of topic names', topics)
        try:
            self.topics: list[str] = [self.resolve_topic_name(t) for t in topics]
        except Exception as err:  # noqa: B902 - rclpy raises rcl's own errors for bad names
            raise ParameterError('topics', f'holds an invalid topic name ({err})',
                                 topics) from None
        self.parameter_nodes = [join_namespace(self.get_namespace(), n) for n in nodes]
        try:
            self.bag = BagWriter(output)
        except (BagWriteError, OSError) as err:
            raise ParameterError('output', str(err), output) from None
        self._bag_lock = threading.Lock()
        self.loop = LoopThread(self)
        self._readers: dict[str, Any] = {}
        self.sequence_gaps = SequenceGaps()
        self._asked: set[str] = set()
        self._repeating: set[str] = set()  # topics with a repeat dropped, each logged once
        self._parameter_clients: dict[str, tuple] = {}
        self.create_timer(DISCOVERY_PERIOD_S, self._discover)
        self.create_timer(flush_period, self._flush)
        self.loop.start()
        self.get_logger().info(f'recording {len(self.topics)} topics into {self.bag.directory}')

    # --- discovery -----------------------------------------------------------------------
    def _discover(self) -> None:
        for topic in self._readers:
            writers = self.count_publishers(topic)
            self.sequence_gaps.writers(topic, writers)
            if writers > 1:  # equal bytes from two writers are two messages
                with self._bag_lock:
                    self.bag.stop_dropping_repeats(topic)
        types = dict(self.get_topic_names_and_types())
        for topic in self.topics:
            if topic in self._readers or topic not in types:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            self._subscribe(topic, types[topic][0], publishers)
        running = {ns.rstrip('/') + '/' + name for name, ns in
                   self.get_node_names_and_namespaces()}
        for node in self.parameter_nodes:
            if node in running and node not in self._parameter_clients:
                self._parameter_clients[node] = (
                    self.create_client(ListParameters, f'{node}/list_parameters'),
                    self.create_client(GetParameters, f'{node}/get_parameters'))
            clients = self._parameter_clients.get(node)
            # A request sent before the service is matched is never answered: wait for it.
            if clients and node not in self._asked and all(c.service_is_ready()
                                                           for c in clients):
                self._asked.add(node)
                self._ask_parameters(node, *clients)

    def _subscribe(self, topic: str, msg_type: str, publishers) -> None:
        try:
            cls = message_class(msg_type)
            with self._bag_lock:
                self.bag.add_topic(topic, msg_type,
                                   [qos_dict(p.qos_profile) for p in publishers],
                                   str(publishers[0].topic_type_hash),
                                   drop_repeats=self.drop_repeats and len(publishers) == 1
                                   and stamps_itself(cls))
        except (BagWriteError, ImportError, AttributeError, ValueError) as err:
            self.get_logger().error(f'cannot record {topic} ({msg_type}): {err}')
            self._readers[topic] = None
            return
        self.sequence_gaps.writers(topic, len(publishers))

        def on_message(data: bytes, info: dict) -> None:
            self._write(topic, data, info)
        self._readers[topic] = self.loop.subscribe(
            cls, topic, adapted_qos([p.qos_profile for p in publishers], keep_all=True),
            on_message)
        self.get_logger().info(f'recording {topic} ({msg_type}, {len(publishers)} '
                               f'publisher{"s" if len(publishers) > 1 else ""})')

    def _write(self, topic: str, data: bytes, info: dict) -> None:
        sequence = info.get('publication_sequence_number') or 0
        self.sequence_gaps.received(topic, sequence)
        with self._bag_lock:
            written = self.bag.write(topic, data, info['received_timestamp'],
                                     info['source_timestamp'], sequence)
        if not written and topic not in self._repeating:
            self._repeating.add(topic)
            self.get_logger().info(f'{topic}: a message equal to the one before it, byte for '
                                   'byte (a sample sent again): kept once, repeats counted')

    # --- parameters ----------------------------------------------------------------------
    def _ask_parameters(self, node: str, lister, getter) -> None:

        def got_values(names: list[str], future) -> None:
            values = future.result().values
            with self._bag_lock:
                self.bag.add_parameters(node, {n: parameter_value_to_python(v)
                                               for n, v in zip(names, values)})
            self.get_logger().info(f'stored the {len(names)} parameters of {node}')

        def got_names(future) -> None:
            names = list(future.result().result.names)
            getter.call_async(GetParameters.Request(names=names)).add_done_callback(
                lambda f: got_values(names, f))

        lister.call_async(ListParameters.Request()).add_done_callback(got_names)

    # --- output --------------------------------------------------------------------------
    def _flush(self) -> None:
        with self._bag_lock:
            self.bag.flush()

    def destroy_node(self) -> None:
        """Stop the loop, then finalise the bag: summary, statistics, metadata.yaml."""
        self.loop.stop()
        if not self.bag.closed:
            self.bag.add_metadata('hyperarm/recorder', self.bag.recorder_record(
                self.sequence_gaps.total, self.sequence_gaps.gaps))
            self.bag.close()
            print(f'{self.NODE_NAME}: {self.bag.written_line(self.sequence_gaps.total)}',
                  file=sys.stderr)
        super().destroy_node()


def main(args=None) -> None:
    """Entry point of ``ros2 run hyperarm recorder_node``."""
    sys.exit(run_node(RecorderNode, args))


if __name__ == '__main__':
    main()
