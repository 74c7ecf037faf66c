"""The lab PC's command lines as docs/lab-pc.md writes them (its first block), run in
its layout with the venv's colcon in place of /opt/ros: the build, flm on PATH, the first twin,
colcon test. A file of its own: the build is the suite's longest single test, and pytest-xdist
hands out whole files."""

import ast
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from test_workspace import PACKAGES, ROOT, VERBS, manifest


def lab_pc_commands() -> list[str]:
    """The command lines of docs/lab-pc.md's first block (the set-up), their comments cut."""
    section = (ROOT / "docs" / "lab-pc.md").read_text()
    start = section.index("```bash\n") + len("```bash\n")
    block = section[start:section.index("```", start)]
    return [re.sub(r"\s+#.*$", "", line).strip() for line in block.splitlines() if line.strip()]


def sourced(workspace: Path, command: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """``command`` in bash after `source install/setup.bash`, as a lab user types it."""
    return subprocess.run(["bash", "-c", f"source install/setup.bash && {command}"],
                          cwd=workspace, capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_the_lab_pc_build_runs_as_the_readme_writes_it(tmp_path):
    """docs/lab-pc.md's set-up block, line by line, in its layout (the repository in
    ~/flm_ws/src/flm), with the venv's colcon in place of /opt/ros: `colcon build
    --symlink-install` installs share/ as docs/installed-share.txt says, compiles the twin's
    kernels where the installed twin imports them from (a symlink build once skipped that, and
    the first twin published after 61-115 s), puts `flm` on PATH (`flm contract`, `flm modes`);
    the first `twin` publishes without compiling; `colcon test --metas src/flm` runs a
    package's tests with pytest and colcon.meta's settings, and `colcon test-result` counts
    them (it once said "Ran 0 tests")."""
    sys.path.insert(0, str(Path(__file__).parent))
    from ros_listener import Listener
    from sensor_msgs.msg import Range

    from flm_common import contract

    commands = lab_pc_commands()
    assert "colcon build --symlink-install" in commands
    workspace = tmp_path / "flm_ws"
    # `git clone <this repository> src/flm`: the working tree as it is, without what git
    # ignores (the numba cache `make env` left beside the sources included: a clone has none,
    # so the build itself must compile the kernels)
    shutil.copytree(ROOT, workspace / "src" / "flm", symlinks=True, ignore=shutil.ignore_patterns(
        ".git", ".venv", "out", "build", "install", "log", "node_modules", ".*_cache", "results",
        ".peer-venv", "__pycache__"))
    done = subprocess.run(["bash", "-c", "colcon build --symlink-install"], cwd=workspace,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    install = workspace / "install"
    for package in PACKAGES:
        assert (install / package / "share" / package / "package.xml").exists()
        marker = install / package / "share" / "ament_index" / "resource_index" / "packages"
        assert (marker / package).exists()
    assert (install / "flm_analysis" / "lib" / "flm_analysis" / "flm").exists()  # ros2 run
    installed = set()
    for package in PACKAGES:
        share = install / package / "share" / package
        installed |= {f"{package}/{p.relative_to(share)}" for p in share.rglob("*")
                      if p.is_file() and p.parent.name != "hook"
                      and not p.name.startswith(("local_setup.", "package."))}
        installed |= {f"{package}/package.xml"} if (share / "package.xml").exists() else set()
    assert installed == manifest()

    # the kernels are compiled where the sourced workspace's flm_sim is
    check = sourced(workspace, "python3 -c 'import flm_sim, flm_sim.physics.kernel_cache as k; "
                               "print(flm_sim.__file__, k.kernels_cached())'")
    module, cached = check.stdout.split()
    assert module.startswith(str(workspace)) and cached == "True", check
    # flm on PATH, as the block's lines call it
    for line in ("flm contract", "flm modes"):
        assert line in commands
        run = sourced(workspace, f"command -v flm && {line}")
        assert run.returncode == 0, run.stderr
        assert run.stdout.splitlines()[0] == str(install / "flm_analysis" / "bin" / "flm")
    assert "hub/move" in sourced(workspace, "flm contract").stdout
    # the first twin: what `ros2 run flm_sim twin` runs, from the sourced workspace
    listener = Listener([(contract.TOPIC_LASER_TIP, Range)], name="lab_pc_listener")
    try:
        twin = subprocess.Popen(
            ["bash", "-c", "source install/setup.bash && exec "
             f"{install / 'flm_sim' / 'lib' / 'flm_sim' / 'twin'} --ros-args "
             # long enough for discovery on a loaded machine (it took longer than a 2 s
             # twin's whole life), and stopped by Ctrl-C once heard
             "-p stop_after_s:=60.0"], cwd=workspace, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True)
        published = listener.wait_for(lambda m: m["laser/tip"], 120.0)
        twin.send_signal(signal.SIGINT)
        output = twin.communicate(timeout=60)[0]
        assert published, f"no laser/tip from the sourced workspace's twin in 120 s:\n{output}"
    finally:
        listener.close()
    assert "compiling the twin's physics kernels" not in output, output
    # colcon test as the block writes it, on one package; colcon.meta's pytest settings apply
    test_line = next(c for c in commands if c.startswith("colcon test "))
    tests, _, results = test_line.partition(" && ")
    assert tests == "colcon test --metas src/flm" and results == "colcon test-result --verbose"
    run = sourced(workspace, f"{tests} --packages-select flm_common", timeout=600)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    command_log = (workspace / "log" / "latest_test" / "flm_common" / "command.log").read_text()
    assert "pytest" in command_log and "--import-mode=importlib" in command_log
    summary = sourced(workspace, results)
    assert summary.returncode == 0, summary.stdout
    counted = re.search(r"Summary: (\d+) tests, 0 errors, 0 failures", summary.stdout)
    assert counted and int(counted.group(1)) > 50, summary.stdout
    # the installed packages declare flm's verbs as entry points of their own: every verb
    # is found in the workspace, and `flm` lists them
    listed = sourced(workspace, "python3 -c 'from importlib.metadata import entry_points; "
                                "from flm_analysis.cli import build_parser; "
                                "print(sorted(build_parser()._subparsers._group_actions[0]"
                                ".choices)); "
                                "print(sorted(e.name for e in entry_points(group=\"flm.verbs\")"
                                f" if str(e.dist.locate_file(\"\")).startswith(\"{workspace}\")))'")
    assert listed.returncode == 0, listed.stderr
    names, installed = (ast.literal_eval(line) for line in listed.stdout.splitlines())
    assert set(names) == set(installed) == VERBS
