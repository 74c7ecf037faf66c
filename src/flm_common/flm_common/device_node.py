"""What every flm node that owns a device has in common: a lifecycle node that releases its
device on cleanup, shutdown, error and destruction (Ctrl-C, SIGTERM), and says its state."""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn


class DeviceNode(LifecycleNode):
    def release(self) -> None:
        """Stop using the device and leave it safe; safe to call twice."""
        raise NotImplementedError

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release()
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self) -> None:
        self.release()
        super().destroy_node()

    def lifecycle_state(self) -> str:
        # rclpy's LifecycleNode has no public accessor of its state's label
        return str(self._state_machine.current_state[1])
