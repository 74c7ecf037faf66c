"""flm_common.launch_rules: what a required node's end means for the launch's exit status,
for every end a lab user meets (a clean stop, a crash, kill -9, a refused parameter file, a
node that would not stop)."""

from __future__ import annotations

import signal

import pytest

from flm_common.launch_rules import exit_outcome


@pytest.mark.parametrize(("returncode", "stopping", "status", "says"), [
    (0, True, 0, ""),  # Ctrl-C: every node stopped cleanly
    (-signal.SIGINT, True, 0, ""),  # a process SIGINT ended
    (-signal.SIGTERM, True, 0, ""),  # launch's escalation, taken
    (-signal.SIGKILL, True, 1, "twin ended with exit status -9 while stopping"),  # it hung
    (1, True, 1, "twin ended with exit status 1 while stopping"),
    (0, False, 0, "twin ended; stopping the others"),  # stop_after_s
    (1, False, 1, "twin ended with exit status 1; stopping the others"),  # bad parameter file
    (-signal.SIGKILL, False, 1, "twin ended with exit status -9; stopping the others"),
    (-signal.SIGSEGV, False, 1, "twin ended with exit status -11; stopping the others"),
])
def test_a_required_nodes_end_sets_the_launchs_status(returncode, stopping, status, says):
    assert exit_outcome("twin", returncode, stopping) == (status, says)
