"""Every executable of the suite is on the venv's PATH and starts: --help, or SIGINT shutdown."""

import shutil
import signal
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

import pytest

from flm_driver.contract import EXECUTABLES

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


@pytest.mark.parametrize("name", NODES)
def test_node_shuts_down_cleanly_on_sigint(name, ros_env, tmp_path):
    args = [shutil.which(name)]
    if name == "replay":  # replay needs a bag, and would end with it
        sys.path.insert(0, str(Path(__file__).parent))
        from synthetic_bags import write_run

        write_run(tmp_path / "bag", duration_s=20.0)
        args += ["--ros-args", "-p", f"bag:={tmp_path / 'bag'}"]
    # the recorder writes its bag under the working directory
    proc = subprocess.Popen(args, env=ros_env, stdout=subprocess.PIPE, cwd=tmp_path,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)
    assert proc.poll() is None, proc.communicate()[1]
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "Traceback" not in err


def test_flm_reports_a_usage_error_without_traceback():
    done = subprocess.run([shutil.which("flm"), "no-such-command"], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert "invalid choice" in done.stderr
