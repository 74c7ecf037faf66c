"""A lifecycle node of flm's in this test process, spun by its own executor thread."""

from __future__ import annotations

import threading

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter


class InProcessNode:
    def __init__(self, node_class, node_kwargs=None, **params):
        """``params``: the node's parameters; ``node_kwargs``: more arguments of the node's
        constructor (a clock)."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        self.node = node_class(context=self.context, parameter_overrides=overrides,
                               **(node_kwargs or {}))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self._stop:
            self.executor.spin_once(timeout_sec=0.05)

    @property
    def state(self):
        return self.node.lifecycle_state()

    def close(self):
        if self._stop:
            return
        self._stop = True
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
