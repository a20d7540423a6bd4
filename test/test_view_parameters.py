# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
How the view asks the nodes' parameter services: one deadline, a late get sent again.

The clients here stand for AsyncParameterClient (its ``services_are_ready`` and a request
that returns rclpy's own Future): they decide which request is answered, which a real
service cannot be made to do on cue. test_ros_view.py runs the same code against real nodes
(each reached at once there: the deadline and the resend are this file's to test).
"""

import threading
import time

from hyperarm_control.ros.view_parameters import ask_nodes
from rclpy.task import Future


class Service:
    """Answers the requests whose number is in ``answers``; the rest are lost on the way."""

    def __init__(self, answers: set[int], ready: bool = True) -> None:
        self.answers, self.ready = answers, ready
        self.sent: list[Future] = []

    def services_are_ready(self) -> bool:
        return self.ready

    def request(self) -> Future:
        future = Future()
        if len(self.sent) in self.answers:
            future.set_result(f'answer {len(self.sent)}')
        self.sent.append(future)
        return future


def ask(services: dict[str, Service], again: bool, timeout: float = 2.0):
    start = time.monotonic()
    futures = ask_nodes(services, set(services), lambda client, _: client.request(), again,
                        timeout=timeout, resend=0.2)
    return futures, time.monotonic() - start


def test_a_get_whose_answer_is_lost_is_sent_again_and_the_late_copy_is_cancelled():
    services = {'/a': Service({1}), '/b': Service({0})}
    futures, _ = ask(services, again=True)
    assert futures['/a'].result() == 'answer 1' and futures['/b'].result() == 'answer 0'
    assert len(services['/a'].sent) == 2 and len(services['/b'].sent) == 1
    assert services['/a'].sent[0].cancelled()


def test_an_answer_to_an_earlier_copy_counts():
    """A node that answers in more than the resend interval is not left out."""
    services = {'/a': Service(set())}

    def answer_the_first_once_it_was_sent_again():
        while len(services['/a'].sent) < 2:
            time.sleep(0.01)
        services['/a'].sent[0].set_result('the first answer')
    answerer = threading.Thread(target=answer_the_first_once_it_was_sent_again)
    answerer.start()
    futures, _ = ask(services, again=True, timeout=30.0)
    answerer.join()
    assert futures['/a'] is services['/a'].sent[0]
    assert all(copy.cancelled() for copy in services['/a'].sent[1:])


def test_a_set_is_never_sent_twice_and_a_missing_node_costs_one_deadline_in_all():
    services = {'/a': Service(set()), '/b': Service(set(), ready=False),
                '/c': Service(set(), ready=False)}
    futures, waited = ask(services, again=False, timeout=1.0)
    assert len(services['/a'].sent) == 1 and not futures['/a'].done()
    assert set(futures) == {'/a'}  # the others never had their services
    assert 1.0 <= waited < 2.0  # not one deadline per missing node
