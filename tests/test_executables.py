"""Every executable of the suite is on the venv's PATH and starts: --help, or SIGINT shutdown."""

import os
import shutil
import signal
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from flm_common.contract import EXECUTABLES

PACKAGES = ("flm_driver", "flm_sensors", "flm_sim", "flm_analysis")


def installed_scripts() -> dict[str, str]:
    scripts = {}
    for package in PACKAGES:
        for ep in metadata.distribution(package).entry_points:
            if ep.group == "console_scripts":
                scripts[ep.name] = package
    return scripts


def test_installed_executables_are_the_contracts():
    shipped = {e.name: e.package for e in EXECUTABLES if e.planned_in is None}
    assert installed_scripts() == shipped


@pytest.mark.parametrize("name", sorted(installed_scripts()))
def test_executable_is_on_path_and_answers_help(name):
    path = shutil.which(name)
    assert path, f"{name} is not on PATH"
    done = subprocess.run([path, "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "usage" in done.stdout.lower()


NODES = sorted(e.name for e in EXECUTABLES if e.planned_in is None and e.name != "flm")


#: how long a node may take to come up on a loaded machine [s]
DEADLINE_S = 120.0


@pytest.fixture
def watch():
    """A function of a namespace: a listener of NAMESPACE/laser/tip, and that topic's name."""
    import dataclasses

    sys.path.insert(0, str(Path(__file__).parent))
    from ros_listener import Listener
    from sensor_msgs.msg import Range

    from flm_common import contract

    made = []

    def make(namespace):
        spec = dataclasses.replace(contract.TOPIC_LASER_TIP,
                                   name=f"{namespace}/{contract.TOPIC_LASER_TIP.name}")
        made.append(Listener([(spec, Range)], name="watcher"))
        return made[-1], spec.name

    yield make
    for listener in made:
        listener.close()


@pytest.mark.parametrize("name", NODES)
def test_node_shuts_down_cleanly_on_sigint(name, ros_env, tmp_path, watch):
    """Ctrl-C while the node works (the twin publishing at 1 kHz) ends it with status 0 and
    logs no error: no traceback, no FATAL, no RCLError of a publish racing the shutdown."""
    # a namespace of its own: a node of the same name from an earlier test may linger in the
    # graph, and a signal sent before this process is up would not test its shutdown
    namespace = f"/sigint_{os.getpid()}_{name}"
    listener, laser = watch(namespace)
    args = [shutil.which(name), "--ros-args", "-r", f"__ns:={namespace}"]
    if name == "replay":  # replay needs a bag, and would end with it
        sys.path.insert(0, str(Path(__file__).parent))
        from synthetic_bags import write_run

        write_run(tmp_path / "bag", duration_s=60.0)
        args += ["-p", f"bag:={tmp_path / 'bag'}", "-p", "delay_s:=0.0"]
    # the recorder writes its bag under the working directory
    proc = subprocess.Popen(args, env=ros_env, stdout=subprocess.PIPE, cwd=tmp_path,
                            stderr=subprocess.PIPE, text=True)
    up = listener.wait_for(lambda _: (name, namespace) in
                           listener.node.get_node_names_and_namespaces(), DEADLINE_S)
    if name in ("twin", "replay"):  # at work: publishing the lasers
        up = up and listener.wait_for(lambda msgs: len(msgs[laser]) > 100, DEADLINE_S)
    assert up and proc.poll() is None, proc.communicate(timeout=10)[1]
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    for bad in ("Traceback", "FATAL", "RCLError"):
        assert bad not in err, err


@pytest.mark.parametrize("name", NODES)
def test_malformed_ros_args_are_one_line_and_status_2(name, ros_env):
    done = subprocess.run([shutil.which(name), "--ros-args", "-p", "serial.port:="],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"{name}: error: bad --ros-args: Couldn't parse parameter override rule: "
        "'-p serial.port:='"]


def test_flm_version():
    done = subprocess.run([shutil.which("flm"), "--version"], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0
    assert done.stdout.strip() == f"flm {metadata.version('flm_analysis')}"


def test_every_positional_argument_has_help():
    import argparse

    from flm_analysis.cli import build_parser

    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    missing = [f"{command} {action.dest}" for command, parser in sub.choices.items()
               for action in parser._actions if not action.option_strings and not action.help]
    assert not missing


def test_flm_info_into_a_closed_pipe_ends_quietly(tmp_path):
    """`flm info BAG | head`: the reader has gone before flm writes."""
    sys.path.insert(0, str(Path(__file__).parent))
    from synthetic_bags import write_run

    write_run(tmp_path / "bag", duration_s=2.0)
    read, write = os.pipe()
    os.close(read)  # head has read its lines and left
    try:
        done = subprocess.run([shutil.which("flm"), "info", str(tmp_path / "bag")],
                              stdout=write, stderr=subprocess.PIPE, text=True, timeout=60)
    finally:
        os.close(write)
    assert done.stderr == ""
    assert done.returncode == 141  # as a shell reports a process ended by SIGPIPE


def test_flm_reports_a_usage_error_without_traceback():
    done = subprocess.run([shutil.which("flm"), "no-such-command"], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert "invalid choice" in done.stderr
