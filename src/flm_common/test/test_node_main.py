"""run_node's handling of a Ctrl-C that lands where Python cannot raise it."""

import subprocess
import sys
import textwrap

import pytest

#: a KeyboardInterrupt raised in a weakref callback: Python reports it through
#: sys.unraisablehook ("Exception ignored in: ..."), as it did for the lock callback of a module
#: being imported when a recorder got Ctrl-C while it was being built
SCRIPT = textwrap.dedent("""
    import sys, weakref
    from flm_common.node_main import quiet_interrupts

    if sys.argv[1] == "quiet":
        sys.unraisablehook = quiet_interrupts(sys.unraisablehook)

    class Thing:
        pass

    def callback(_):
        raise {error}

    thing = Thing()
    ref = weakref.ref(thing, callback)
    del thing
    print("went on")
""")


@pytest.mark.parametrize("error, quiet_says_it", [("KeyboardInterrupt", False),
                                                  ("ValueError('a real bug')", True)])
def test_a_ctrl_c_in_a_callback_python_cannot_raise_in_says_nothing(error, quiet_says_it):
    """Checked against CPython's own report of an unraisable exception (the default hook)."""
    code = SCRIPT.format(error=error)
    plain = subprocess.run([sys.executable, "-c", code, "plain"], capture_output=True,
                           text=True, timeout=60)
    quiet = subprocess.run([sys.executable, "-c", code, "quiet"], capture_output=True,
                           text=True, timeout=60)
    assert "Exception ignored in" in plain.stderr and "Traceback" in plain.stderr
    assert plain.stdout == quiet.stdout == "went on\n"
    assert ("Traceback" in quiet.stderr) is quiet_says_it, quiet.stderr


#: a node whose construction fails as rcl fails it when Ctrl-C took the context meanwhile,
#: the same Ctrl-C's KeyboardInterrupt landing while run_node tells a stop from a failure
#: (seen with the daq under make test-repeat LOAD=2: a traceback and exit status -2)
RACE = textwrap.dedent("""
    import sys
    import rclpy.utilities
    from flm_common import node_main

    def make_node():
        def interrupted(*args, **kwargs):
            raise KeyboardInterrupt
        rclpy.utilities.ok = interrupted
        raise RuntimeError("Failed to create lifecycle state machine: rcl node's context is "
                           "invalid")

    sys.exit(node_main.run_node(make_node, ["node"]))
""")


def test_a_ctrl_c_while_a_failed_start_is_told_from_a_stop_is_a_stop():
    done = subprocess.run([sys.executable, "-c", RACE], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr


#: a node that stops cleanly, while rclpy's own SIGINT handler shuts the context down between
#: try_shutdown's check and its call (seen with the daq under make test-repeat LOAD=2)
SHUTDOWN_RACE = textwrap.dedent("""
    import sys
    import rclpy.utilities
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.node import Node
    from flm_common import node_main

    class Stops(Node):
        def __init__(self):
            super().__init__("shutdown_race")
            self.create_timer(0.1, lambda: rclpy.try_shutdown())

    def raced():
        raise RCLError("failed to shutdown: rcl_shutdown already called on the given context")

    rclpy.utilities.try_shutdown = raced
    sys.exit(node_main.run_node(Stops, ["node"]))
""")


def test_a_context_shut_down_by_the_signal_handler_meanwhile_is_a_clean_stop():
    done = subprocess.run([sys.executable, "-c", SHUTDOWN_RACE], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr


#: a Ctrl-C that lands inside rclpy's C++ while it converts a message for a callback: pybind11
#: turns the KeyboardInterrupt into "Unable to convert call argument '0' to Python object"
#: (the compare node under make test-repeat LOAD=2); the executor here does what pybind11 does
CONVERTED = textwrap.dedent("""
    import os, signal, sys, time
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from flm_common import node_main

    class Converting(SingleThreadedExecutor):
        def spin_once(self, timeout_sec=None):
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(1.0)
            except KeyboardInterrupt:
                raise RuntimeError("Unable to convert call argument '0' to Python object") \
                    from None

    sys.exit(node_main.run_node(lambda: Node("converted"), ["node"], executor=Converting))
""")

#: the same error without a Ctrl-C: a real failure, told as one
NOT_A_STOP = CONVERTED.replace("os.kill(os.getpid(), signal.SIGINT)", "raise KeyboardInterrupt")


def test_a_ctrl_c_converted_by_rclpys_cpp_into_another_error_is_a_stop():
    done = subprocess.run([sys.executable, "-c", CONVERTED], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr


def test_that_error_without_a_ctrl_c_is_told_as_a_failure():
    done = subprocess.run([sys.executable, "-c", NOT_A_STOP], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode != 0
    assert "Unable to convert call argument" in done.stderr
