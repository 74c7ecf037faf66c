"""A test-side listener: subscribes to contract topics in this process with an EventsExecutor
in a background thread, keeping every message with its arrival time."""

from __future__ import annotations

import threading
import time
from collections import defaultdict

import rclpy
from flm_common.ros_qos import qos_profile
from rclpy.experimental import EventsExecutor


class Listener:
    def __init__(self, topics, name="listener"):
        """``topics``: list of (TopicSpec, message class)."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.messages = defaultdict(list)
        self.arrivals = defaultdict(list)  # time.monotonic() of each message's arrival
        self.lock = threading.Lock()
        for spec, cls in topics:
            self.node.create_subscription(cls, spec.name, self._keeper(spec.name),
                                          qos_profile(spec))
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _keeper(self, topic):
        def keep(msg):
            now = time.monotonic()
            with self.lock:
                self.messages[topic].append(msg)
                self.arrivals[topic].append(now)
        return keep

    def _spin(self):
        # spin_once in a loop: shutting an EventsExecutor down while spin() runs in another
        # thread blocks
        while not self._stop:
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if predicate(self.messages):
                    return True
            time.sleep(0.05)
        return False

    def call(self, srv_type, name, request, timeout=10.0):
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=timeout), f"no service {name}"
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert future.done(), f"{name} did not answer"
        return future.result()

    def close(self):
        self._stop = True
        self.thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
