"""A test-side listener: subscribes to contract topics in this process with an EventsExecutor
in a background thread, keeping every message with its arrival time. Its subscriptions keep
the recorder's history (flm_common.ros_qos.reader_qos): a listener starved for a moment on a
busy machine loses nothing, so a test that counts every sample measures the publisher."""

from __future__ import annotations

import threading
import time
from collections import defaultdict

import rclpy
from rclpy.experimental import EventsExecutor

from flm_common.ros_qos import reader_qos


class Listener:
    def __init__(self, topics, name="listener", raw=False):
        """``topics``: list of (TopicSpec, message class); ``raw``: keep the serialized bytes
        (decoded by the test afterwards), as the recorder subscribes: nothing decoded in the
        callback, for a test that needs every 1 kHz sample on a busy machine."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.messages = defaultdict(list)
        self.arrivals = defaultdict(list)  # time.monotonic() of each message's arrival
        self.lock = threading.Lock()
        for spec, cls in topics:
            self.node.create_subscription(cls, spec.name, self._keeper(spec.name),
                                          reader_qos(spec), raw=raw)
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

    def service_graph(self, name):
        """What this listener's graph holds of service ``name``: the DDS endpoints of its
        request and reply topics (node, GID), for a failure's message."""
        fq = self.node.resolve_service_name(name)
        lines = []
        for kind, topic, query in (
                ("request readers", f"rq{fq}Request", self.node.get_subscriptions_info_by_topic),
                ("reply writers", f"rr{fq}Reply", self.node.get_publishers_info_by_topic)):
            found = query(topic, no_mangle=True)
            lines.append(f"{kind} of {fq}: {len(found)}")
            lines += [f"  {e.node_namespace}/{e.node_name} gid {bytes(e.endpoint_gid).hex()}"
                      for e in found]
        lines.append(f"nodes: {self.node.get_fully_qualified_node_names()}")
        return "\n".join(lines)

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
