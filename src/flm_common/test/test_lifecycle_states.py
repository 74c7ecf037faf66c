"""flm_common.lifecycle_states against rcl_lifecycle's default state machine (the managed-nodes
design, design.ros2.org/articles/node_lifecycle.html: each transition's callback outcome and the
primary state it ends in). tests/test_hub_driver.py checks the same labels against a running
node's own ``get_state`` service."""

from __future__ import annotations

import pytest

from flm_common.lifecycle_states import LifecycleStates


@pytest.mark.parametrize(("path", "expected"), [
    ([("configure", "success")], "inactive"),
    ([("configure", "failure")], "unconfigured"),
    ([("configure", "success"), ("activate", "success")], "active"),
    ([("configure", "success"), ("activate", "failure")], "inactive"),
    ([("configure", "success"), ("activate", "success"), ("deactivate", "success")],
     "inactive"),
    ([("configure", "success"), ("cleanup", "success")], "unconfigured"),
    ([("configure", "success"), ("activate", "success"), ("shutdown", "success")],
     "finalized"),
    # an exception in a callback: errorprocessing, then on_error's outcome decides
    ([("configure", "success"), ("activate", "error")], "inactive"),
    ([("configure", "success"), ("activate", "error"), ("error", "success")], "unconfigured"),
    ([("configure", "error"), ("error", "failure")], "finalized"),
])
def test_each_outcome_ends_in_the_default_state_machines_state(path, expected):
    states = LifecycleStates()
    assert states.label == "unconfigured"
    for transition, outcome in path:
        states.after(transition, outcome)
    assert states.label == expected
