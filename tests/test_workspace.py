"""The workspace is lint-clean and builds with colcon as on a lab PC: every package declares in
package.xml the ROS packages and rosdep keys its code and launch files import, and the installed
share/ trees hold exactly what docs/installed-share.txt (and so the README) names."""

import ast
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("flm_common", "flm_driver", "flm_sensors", "flm_sim", "flm_analysis", "flm_bringup")
MANIFEST = ROOT / "docs" / "installed-share.txt"
#: an imported module -> its package.xml key (a ROS package, or a rosdep key of rosdistro)
DEPENDENCY_KEYS = {
    "numpy": "python3-numpy", "scipy": "python3-scipy", "numba": "python3-numba",
    "yaml": "python3-yaml", "serial": "python3-serial", "matplotlib": "python3-matplotlib",
    "rosbags": "python3-rosbags-pip",
}
ROS_PACKAGES = {
    "rclpy", "launch", "launch_ros", "ament_index_python", "rcl_interfaces", "builtin_interfaces",
    "geometry_msgs", "sensor_msgs", "std_msgs", "std_srvs", "trajectory_msgs", "diagnostic_msgs",
    "rosgraph_msgs", "visualization_msgs", "lifecycle_msgs", "dynamixel_sdk", *PACKAGES,
}
#: the packages with nodes, their configs and launch files (flm_common has none)
NODE_PACKAGES = ("flm_driver", "flm_sensors", "flm_sim", "flm_analysis", "flm_bringup")
#: who may import whom: flm_common at the ground; the device packages and the twin on it, the
#: twin using the devices' emulators (and the servo's parameters they read) for `flm emulate`;
#: flm_analysis on top; nothing imports flm_analysis; flm_bringup beside it on flm_common
LAYERS = {
    "flm_common": set(),
    "flm_driver": {"flm_common"},
    "flm_sensors": {"flm_common"},
    "flm_sim": {"flm_common", "flm_driver", "flm_sensors"},
    "flm_analysis": {"flm_common", "flm_driver", "flm_sensors", "flm_sim"},
    # it starts the others' nodes by name, imports none of them
    "flm_bringup": {"flm_common"},
}
#: what of the device packages the twin may use: their emulators
DEVICE_MODULES_FOR_THE_TWIN = {
    "flm_driver": {"servo_emulator", "control_table", "hub_parameters"},
    "flm_sensors": {"daq_emulator", "daq_settings"},
}
#: imported only where the user chose them, with an install hint when absent (README): an NI
#: card's driver, flm sweep's engine and table, flm view's server (rosdistro has no keys
#: for them; pip)
OPTIONAL = {"nidaqmx", "dask", "distributed", "pyarrow", "tqdm", "foxglove"}


def imported_modules(package: str) -> set[str]:
    """Top-level modules the package's code and launch files import (stdlib and its own
    modules left out)."""
    pkg = ROOT / "src" / package
    launch = sorted((pkg / "launch").glob("*.py"))
    names = set()
    for path in [*sorted((pkg / package).rglob("*.py")), *launch]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"__future__", package} - \
        {p.stem for p in launch}


def test_ruff_is_clean():
    done = subprocess.run([sys.executable, "-m", "ruff", "check", str(ROOT)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


def test_mypy_is_clean():
    """Every package's code type-checks (pyproject.toml's [tool.mypy]: no ignore without its
    code, none unused)."""
    done = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.parametrize("package", PACKAGES)
def test_package_layout_is_ament_python(package):
    pkg = ROOT / "src" / package
    root = ET.parse(pkg / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == package
    assert root.find("export/build_type").text == "ament_python"
    nodes = ("config", "launch") if package in NODE_PACKAGES else ()
    for required in ("setup.py", "setup.cfg", f"resource/{package}", *nodes, "test",
                     f"{package}/__init__.py"):
        assert (pkg / required).exists(), required
    assert f"$base/lib/{package}" in (pkg / "setup.cfg").read_text()


def flm_imports(package: str) -> set[str]:
    """The flm modules (``package.module``) the package's code and launch files import."""
    pkg = ROOT / "src" / package
    found = set()
    for path in [*sorted((pkg / package).rglob("*.py")), *sorted((pkg / "launch").glob("*.py"))]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found |= ({node.module} if "." in node.module else
                          {f"{node.module}.{alias.name}" for alias in node.names})
    return {name for name in found if name.split(".")[0] in PACKAGES}


@pytest.mark.parametrize("package", PACKAGES)
def test_imports_keep_to_the_layers(package):
    """flm_common at the ground, flm_analysis on top, the twin on the devices' emulators only
    (the rule of issue 19); tests may cross it, code and launch files not."""
    modules = flm_imports(package)
    others = {m.split(".")[0] for m in modules} - {package}
    assert others <= LAYERS[package], f"{package} imports {sorted(others - LAYERS[package])}"
    if package == "flm_sim":
        for device, allowed in DEVICE_MODULES_FOR_THE_TWIN.items():
            used = {m.split(".")[1] for m in modules if m.startswith(device + ".")}
            assert used <= allowed, f"flm_sim uses {device}'s {sorted(used - allowed)}"


def test_flm_finds_each_packages_commands_through_entry_points():
    """flm_analysis/cli.py hard-codes no package: each registers its command families under
    the flm.commands entry points of its setup.py, and each of those loads."""
    from flm_analysis.cli import command_registers

    registers = dict(command_registers())
    assert set(registers) == {"contract", "twin_analyses", "linearize", "shape", "simulate",
                              "emulate", "sweep", "demo", "bags", "calibrate", "bringup"}
    assert all(callable(r) for r in registers.values())
    declared = {package: re.findall(r'"(\w+) = (flm_\w+)\.', (ROOT / "src" / package /
                                                             "setup.py").read_text())
                for package in PACKAGES}
    for package, entries in declared.items():
        for _, module_package in entries:
            assert module_package == package, (package, entries)


def test_package_xml_depends_on_the_flm_packages_it_imports():
    for package in PACKAGES:
        root = ET.parse(ROOT / "src" / package / "package.xml").getroot()
        deps = {d.text for d in root.iter("exec_depend")}
        code = "\n".join(p.read_text() for p in (ROOT / "src" / package / package).rglob("*.py"))
        for other in PACKAGES:
            if other != package and (f"from {other}" in code or f"import {other}" in code):
                assert other in deps, f"{package} imports {other} but does not depend on it"


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_declares_every_import(package):
    root = ET.parse(ROOT / "src" / package / "package.xml").getroot()
    declared = {d.text for d in root.iter("exec_depend")}
    for module in sorted(imported_modules(package) - OPTIONAL):
        assert module in ROS_PACKAGES or module in DEPENDENCY_KEYS, \
            f"{package} imports {module}: give it a package.xml key in this test's tables"
        key = module if module in ROS_PACKAGES else DEPENDENCY_KEYS[module]
        assert key in declared, f"{package} imports {module} but package.xml lacks {key}"


def test_a_license_file_matches_the_package_xml_license():
    text = (ROOT / "LICENSE").read_text()
    for package in PACKAGES:
        license_ = ET.parse(ROOT / "src" / package / "package.xml").getroot().findtext("license")
        assert license_ == "Apache-2.0"
        assert "Apache License" in text and "Version 2.0, January 2004" in text


def manifest() -> set[str]:
    return {line.strip() for line in MANIFEST.read_text().splitlines()
            if line.strip() and not line.startswith("#")}


def test_the_readme_names_only_installed_share_files():
    readme = (ROOT / "README.md").read_text()
    named = set(re.findall(r"share/(flm_\w+/[\w./-]+\w)", readme))
    assert named, "the README says what share/ holds"
    assert named <= manifest(), named - manifest()
    # and every file the README points at in the sources is one that gets installed
    for source in set(re.findall(r"src/(flm_\w+)/((?:config|launch|security)/[\w.-]+\w)",
                                 readme)):
        assert "/".join(source) in manifest(), source


@pytest.mark.slow
def lab_pc_commands() -> list[str]:
    """The command lines of the README's "On the lab PC" block, their comments cut."""
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## On the lab PC"):]
    start = section.index("```bash\n") + len("```bash\n")
    block = section[start:section.index("```", start)]
    return [re.sub(r"\s+#.*$", "", line).strip() for line in block.splitlines() if line.strip()]


def sourced(workspace: Path, command: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """``command`` in bash after `source install/setup.bash`, as a lab user types it."""
    return subprocess.run(["bash", "-c", f"source install/setup.bash && {command}"],
                          cwd=workspace, capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_the_lab_pc_build_runs_as_the_readme_writes_it(tmp_path):
    """The README's lab-PC block, line by line, in its layout (the repository in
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
    check = sourced(workspace, "python3 -c 'import flm_sim, flm_sim.kernel_cache as k; "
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
             "-p stop_after_s:=2.0"], cwd=workspace, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True)
        assert listener.wait_for(lambda m: m["laser/tip"], 120.0)
        output = twin.communicate(timeout=60)[0]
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
    # the installed packages declare flm's commands as entry points of their own: every
    # family is found in the workspace, and `flm` builds with them
    listed = sourced(workspace, "python3 -c 'from importlib.metadata import entry_points; "
                                "from flm_analysis.cli import build_parser; "
                                "print(sorted(build_parser()._subparsers._group_actions[0]"
                                ".choices)); "
                                "print(sorted(e.name for e in entry_points(group=\"flm.commands\")"
                                f" if str(e.dist.locate_file(\"\")).startswith(\"{workspace}\")))'")
    assert listed.returncode == 0, listed.stderr
    names, families = (ast.literal_eval(line) for line in listed.stdout.splitlines())
    assert set(names) >= {"contract", "modes", "calibrate", "emulate", "sweep", "demo",
                          "compare", "bringup"}
    assert families == ["bags", "bringup", "calibrate", "contract", "demo", "emulate",
                        "linearize", "shape", "simulate", "sweep", "twin_analyses"]


#: the modules that may use rclpy, directly or through another flm module: nodes, the node
#: helpers of flm_common, message encoders and the commands and studies that run nodes or
#: encode messages. Everything else is a pure core, tested without DDS (issue 19, part 4).
ROS_SIDE = {
    "flm_common": {"device_node", "diagnostics", "hub_interface", "message_templates",
                   "node_main", "ros_parameters", "ros_qos"},
    "flm_driver": {"hub_driver_node"},
    "flm_sensors": {"daq_node"},
    "flm_sim": {"twin_node", "twin_messages", "twin_bag", "emulate_command",
                "simulate_command"},
    "flm_analysis": {"recorder_node", "replay_node", "compare_node", "demo_command",
                     "bag_commands",
                     "against_twin", "twin_study"},
    "flm_bringup": {"move_client", "bringup_command", "view_command"},
}


def module_imports() -> dict[str, set[str]]:
    """Each flm module (``package.module``) and what it imports, at any depth of its code."""
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / "src" / package / package).glob("*.py")):
            found = set()
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    found |= {alias.name for alias in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    found.add(node.module)
                    if node.module in PACKAGES:
                        found |= {f"{node.module}.{alias.name}" for alias in node.names}
            out[f"{package}.{path.stem}"] = found
    return out


def test_only_nodes_and_their_helpers_use_rclpy():
    """The pure cores (protocols, physics, signal processing, bag logic, the supervisors and
    pacers of part 4) never import rclpy, not even through another flm module."""
    imports = module_imports()
    ros = {m for m, found in imports.items() if any(x.split(".")[0] == "rclpy" for x in found)}
    grew = True
    while grew:
        before = len(ros)
        ros |= {m for m, found in imports.items() if found & ros}
        grew = len(ros) > before
    allowed = {f"{package}.{module}" for package, modules in ROS_SIDE.items()
               for module in modules}
    assert ros <= allowed, f"pure modules that reach rclpy: {sorted(ros - allowed)}"
    for core in ("flm_driver.hub_supervisor", "flm_sensors.daq_reader", "flm_sim.twin_pacer",
                 "flm_analysis.recording", "flm_common.bag_reader",
                 "flm_common.lifecycle_states", "flm_common.health"):
        assert core in imports and core not in ros, core


@pytest.mark.parametrize("package", PACKAGES)
def test_each_module_names_its_public_api(package):
    """Every module says what it exports (``__all__``), and each name in it exists."""
    missing = []
    for path in sorted((ROOT / "src" / package / package).glob("*.py")):
        if path.name == "__init__.py":
            continue
        tree = ast.parse(path.read_text())
        exported = [node for node in tree.body if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets)]
        if not exported:
            missing.append(path.name)
            continue
        names = ast.literal_eval(exported[0].value)
        defined = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef,
                                                               ast.ClassDef))}
        for node in tree.body:
            if isinstance(node, ast.Assign):
                defined |= {t.id for t in node.targets if isinstance(t, ast.Name)}
            elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                defined.add(node.target.id)
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                defined |= {(a.asname or a.name).split(".")[0] for a in node.names}
        assert set(names) <= defined, f"{path.name}: {sorted(set(names) - defined)}"
    assert not missing, f"{package}: modules without __all__: {missing}"
