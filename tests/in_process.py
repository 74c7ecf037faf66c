"""A lifecycle node of flm's in this test process, spun by its own executor thread."""

from __future__ import annotations

import threading

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter


class InProcessNode:
    def __init__(self, node_class, node_kwargs=None, made_in_spin_thread=False,
                 executor=SingleThreadedExecutor, **params):
        """``params``: the node's parameters; ``node_kwargs``: more arguments of the node's
        constructor (a clock). ``made_in_spin_thread``: the node is made (and autostarts) in
        the thread that then spins it, as run_node makes and spins it in a process's main
        thread: what the node asks of its thread there (SCHED_FIFO, flm_common.realtime) is
        then the spinning thread's, not the test's. ``executor``: the executor class the
        node's main() spins it with (rclpy.experimental.EventsExecutor for the nodes of 1 kHz
        data: a SingleThreadedExecutor's spin_once, one callback per wait set, fell 50-260 ms
        behind the twin's lasers)."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        self.executor = executor(context=self.context)
        self._stop = False

        def make():
            self.node = node_class(context=self.context, parameter_overrides=overrides,
                                   **(node_kwargs or {}))
            self.executor.add_node(self.node)

        if made_in_spin_thread:
            made = threading.Event()
            failure: list[BaseException] = []

            def run():
                try:
                    make()
                except BaseException as exc:  # handed to the constructor's thread
                    failure.append(exc)
                    return
                finally:
                    made.set()
                self._spin()

            self.thread = threading.Thread(target=run, daemon=True)
            self.thread.start()
            made.wait()
            if failure:
                rclpy.try_shutdown(context=self.context)
                raise failure[0]
        else:
            make()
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
