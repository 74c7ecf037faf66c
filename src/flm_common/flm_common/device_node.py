"""What every flm node that owns a device has in common: a lifecycle node that opens its device
on configure (creating its data publishers there, as lifecycle publishers, so that nothing goes
out unless it is active), releases it on cleanup, shutdown, error and destruction (Ctrl-C,
SIGTERM), and knows its state without reading rclpy's private attributes."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.lifecycle.publisher import LifecyclePublisher
from rclpy.qos import QoSProfile

from flm_common.lifecycle_states import LifecycleStates, Outcome, Transition

__all__ = ["DeviceNode"]

_OUTCOMES: dict[TransitionCallbackReturn, Outcome] = {
    TransitionCallbackReturn.SUCCESS: "success", TransitionCallbackReturn.FAILURE: "failure",
    TransitionCallbackReturn.ERROR: "error"}


class DeviceNode(LifecycleNode):
    """Subclasses implement :meth:`configure_device` (open the device, make the publishers with
    :meth:`data_publisher`), :meth:`activate_device`, :meth:`deactivate_device` and
    :meth:`release`."""

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        self._states = LifecycleStates()
        self._data_publishers: list[LifecyclePublisher] = []
        super().__init__(node_name, **kwargs)

    # -- what a device node does ------------------------------------------------------------
    def configure_device(self) -> bool:
        """Open the device and make the data publishers; False (having said why) to stay
        unconfigured."""
        raise NotImplementedError

    def activate_device(self) -> bool:
        """Start acquiring or controlling; False (having said why) to stay inactive. The data
        publishers are enabled before this runs, so the first samples are not dropped."""
        return True

    def deactivate_device(self) -> None:
        """Stop acquiring or controlling, the device left safe (publishers still enabled)."""

    def release(self) -> None:
        """Stop using the device and leave it safe; safe to call twice."""
        raise NotImplementedError

    def data_publisher(self, msg_type: Any, topic: str, qos: QoSProfile) -> LifecyclePublisher:
        """A lifecycle publisher, destroyed again on cleanup: call from configure_device."""
        publisher: LifecyclePublisher = self.create_lifecycle_publisher(msg_type, topic, qos)
        self._data_publishers.append(publisher)
        return publisher

    def lifecycle_state(self) -> str:
        """The label of the node's primary state: ``unconfigured``, ``inactive``, ``active``
        or ``finalized`` (what the node's ``get_state`` service answers)."""
        return self._states.label

    # -- rclpy's transition callbacks ---------------------------------------------------------
    def _transition(self, transition: Transition,
                    body: Callable[[], TransitionCallbackReturn]) -> TransitionCallbackReturn:
        result = body()
        self._states.after(transition, _OUTCOMES[result])
        return result

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Configure: the device's own step, its failure logged, the transition's result."""
        def body() -> TransitionCallbackReturn:
            if self.configure_device():
                return TransitionCallbackReturn.SUCCESS
            self._destroy_data_publishers()
            return TransitionCallbackReturn.FAILURE
        return self._transition("configure", body)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Activate: the lifecycle publishers, then the device's own step."""
        def body() -> TransitionCallbackReturn:
            result = super(DeviceNode, self).on_activate(state)  # enables the publishers
            if result != TransitionCallbackReturn.SUCCESS:
                return result
            if self.activate_device():
                return TransitionCallbackReturn.SUCCESS
            super(DeviceNode, self).on_deactivate(state)
            return TransitionCallbackReturn.FAILURE
        return self._transition("activate", body)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Deactivate: the device's own step, then the lifecycle publishers."""
        def body() -> TransitionCallbackReturn:
            self.deactivate_device()
            return super(DeviceNode, self).on_deactivate(state)
        return self._transition("deactivate", body)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Cleanup: release the device."""
        return self._transition("cleanup", self._release)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Shutdown: release the device."""
        return self._transition("shutdown", self._release)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Error: release the device."""
        return self._transition("error", self._release)

    def _release(self) -> TransitionCallbackReturn:
        self.release()
        self._destroy_data_publishers()
        return TransitionCallbackReturn.SUCCESS

    def _destroy_data_publishers(self) -> None:
        for publisher in self._data_publishers:
            self.destroy_lifecycle_publisher(publisher)
        self._data_publishers.clear()

    def destroy_node(self) -> None:
        """Release the device, then leave the graph now. rclpy's LifecycleNode keeps its
        lifecycle services in a C++ state machine that holds the node's handle: destroy_node()
        alone leaves the node, its participant and those services alive until the garbage
        collector takes the state machine (seconds, or never between two collections). A new
        node's client then saw the old node's get_state half torn down (one request reader,
        two reply writers) and rmw_fastrtps never called the service available (tests: the
        hub_driver lifecycle test's 30 s discovery failure; the bug family of ros2/rclpy#1710).
        The state machine is destroyed here with the node."""
        self.release()
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()
