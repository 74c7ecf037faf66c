"""flm_common.realtime against the kernel: the thread that asks runs at SCHED_FIFO as
sched_getscheduler(2) reports it for that thread alone; without the right (an unprivileged user
with no rtprio limit) the refusal is the kernel's EPERM, said with the way to be given it."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import pytest

from flm_common.realtime import (
    EMULATOR_PRIORITY_ENV,
    MAX_PRIORITY,
    THREAD_PRIORITY,
    ask_for_fifo,
    emulator_priority,
)


def in_a_thread(priority: int):
    """ask_for_fifo(priority) in a new thread: (its result, the kernel's policy and priority of
    that thread, the kernel's policy of the main thread meanwhile)."""
    out = {}

    def run() -> None:
        out["result"] = ask_for_fifo(priority)
        out["policy"] = os.sched_getscheduler(threading.get_native_id())
        out["priority"] = os.sched_getparam(threading.get_native_id()).sched_priority
        out["main"] = os.sched_getscheduler(os.getpid())

    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    return out


@pytest.mark.skipif(os.geteuid() != 0, reason="SCHED_FIFO needs root or an rtprio limit")
@pytest.mark.parametrize("priority", [1, 50, MAX_PRIORITY])
def test_the_asking_thread_alone_runs_at_sched_fifo(priority):
    got = in_a_thread(priority)
    assert got["policy"] == os.SCHED_FIFO and got["priority"] == priority
    assert got["main"] == os.SCHED_OTHER  # Linux schedules threads: the others are untouched
    result = got["result"]
    assert result.granted and result.policy == "SCHED_FIFO" and result.priority == priority
    assert result.text() == f"SCHED_FIFO priority {priority}"


def test_zero_asks_for_nothing():
    got = in_a_thread(0)
    assert got["policy"] == os.SCHED_OTHER
    assert got["result"].granted and got["result"].asked == 0
    assert "not asked" in got["result"].text()


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to become another user")
def test_without_the_right_the_kernels_refusal_is_said_and_nothing_raises():
    # imported first: the unprivileged user may not read the interpreter's files
    code = ("import os, resource; from flm_common.realtime import ask_for_fifo; "
            "resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0)); "
            "os.setgid(65534); os.setuid(65534); r = ask_for_fifo(50); "
            "print(r.granted, r.policy, os.sched_getscheduler(0) == os.SCHED_OTHER); "
            "print(r.text())")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    first, text = done.stdout.splitlines()
    assert first == "False SCHED_OTHER True"
    assert "SCHED_FIFO priority 50 refused (Operation not permitted)" in text
    assert "rtprio" in text and "docs/realtime.md" in text


@pytest.mark.parametrize("priority", [-1, MAX_PRIORITY + 1])
def test_a_priority_out_of_range_is_refused(priority):
    with pytest.raises(ValueError, match="thread_priority must be 0-99"):
        ask_for_fifo(priority)
    assert THREAD_PRIORITY.low == 0 and THREAD_PRIORITY.high == MAX_PRIORITY


@pytest.mark.parametrize(("text", "priority"), [(None, 0), ("", 0), ("0", 0), ("60", 60),
                                                (" 99 ", 99)])
def test_the_emulators_priority_comes_from_its_environment_variable(monkeypatch, text,
                                                                     priority):
    if text is None:
        monkeypatch.delenv(EMULATOR_PRIORITY_ENV, raising=False)
    else:
        monkeypatch.setenv(EMULATOR_PRIORITY_ENV, text)
    assert emulator_priority() == priority


@pytest.mark.parametrize("text", ["100", "-1", "high", "6.5"])
def test_a_bad_emulator_priority_names_its_variable(monkeypatch, text):
    monkeypatch.setenv(EMULATOR_PRIORITY_ENV, text)
    with pytest.raises(ValueError, match="FLM_EMULATOR_PRIORITY must be 0-99"):
        emulator_priority()

