"""The workspace is lint-clean and builds with colcon as on a lab PC: every package declares in
package.xml the ROS packages and rosdep keys its code and launch files import, and the installed
share/ trees hold exactly what docs/installed-share.txt (and so the README) names."""

import ast
import re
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
#: card's driver, flm sweep's engine and table, flm view's server, flm identify's python-control
#: (rosdistro has no keys for them; pip)
OPTIONAL = {"nidaqmx", "dask", "distributed", "pyarrow", "tqdm", "foxglove", "control"}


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
    (docs/architecture.md); tests may cross it, code and launch files not."""
    modules = flm_imports(package)
    others = {m.split(".")[0] for m in modules} - {package}
    assert others <= LAYERS[package], f"{package} imports {sorted(others - LAYERS[package])}"
    if package == "flm_sim":
        for device, allowed in DEVICE_MODULES_FOR_THE_TWIN.items():
            used = {m.split(".")[1] for m in modules if m.startswith(device + ".")}
            assert used <= allowed, f"flm_sim uses {device}'s {sorted(used - allowed)}"


#: every `flm` verb, one entry point each
VERBS = {"attach", "bringup", "buckling", "calibrate", "compare", "contract", "demo", "emulate",
         "identify", "control", "study",
         "info", "linearize", "modes", "move", "reindex", "security-policy", "shape", "simulate",
         "sweep", "view"}


def test_flm_finds_each_verb_through_its_own_entry_point():
    """flm_analysis/cli.py hard-codes no package: each package names its verbs under the
    flm.verbs entry points of its setup.py, one entry point a verb, each in its own package,
    and each registers exactly the verb it is named for."""
    import argparse

    from flm_analysis.cli import verbs

    found = verbs()
    assert set(found) == VERBS
    for name, entry in found.items():
        sub = argparse.ArgumentParser().add_subparsers()
        entry.load()(sub)
        assert list(sub.choices) == [name], (name, list(sub.choices))
    declared = {package: re.findall(r'"([\w-]+) = (flm_\w+)\.', (ROOT / "src" / package /
                                                               "setup.py").read_text())
                for package in PACKAGES}
    for package, entries in declared.items():
        for _, module_package in entries:
            assert module_package == package, (package, entries)


@pytest.mark.parametrize(("argv", "loaded"), [(["--help"], set()), (["modes", "--help"],
                                                                      {"modes"})])
def test_flm_loads_only_the_verb_it_runs(argv, loaded):
    """`flm --help` imports no verb's module (it lists the verbs from their entry points);
    `flm modes --help` imports modes' module alone (a fresh interpreter's sys.modules)."""
    code = ("import sys; from flm_analysis.cli import main, verbs\n"
            "try:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
            "print([n for n, e in verbs().items() if e.module in sys.modules])")
    done = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    from flm_analysis.cli import verbs

    imported = set(ast.literal_eval(done.stdout.strip().splitlines()[-1]))
    # the verbs that share the module (modes, attach, buckling) come with it
    modules = {e.module for n, e in verbs().items() if n in loaded}
    assert imported == {n for n, e in verbs().items() if e.module in modules}, imported


def test_package_xml_depends_on_the_flm_packages_it_imports():
    for package in PACKAGES:
        root = ET.parse(ROOT / "src" / package / "package.xml").getroot()
        deps = {d.text for d in root.iter("exec_depend")}
        code = "\n".join(p.read_text() for p in (ROOT / "src" / package / package).rglob("*.py"))
        for other in PACKAGES:
            if other != package and (f"from {other}" in code or f"import {other}" in code):
                assert other in deps, f"{package} imports {other} but does not depend on it"


#: what a package runs without importing it: flm_bringup starts the other packages' nodes by
#: name (ros2 launch, flm bringup)
RUN_BY_NAME = {"flm_bringup": {"flm_driver", "flm_sensors", "flm_sim", "flm_analysis"}}


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_declares_exactly_what_the_package_imports(package):
    root = ET.parse(ROOT / "src" / package / "package.xml").getroot()
    declared = {d.text for d in root.iter("exec_depend")}
    keys = set()
    for module in sorted(imported_modules(package) - OPTIONAL):
        assert module in ROS_PACKAGES or module in DEPENDENCY_KEYS, \
            f"{package} imports {module}: give it a package.xml key in this test's tables"
        keys.add(module if module in ROS_PACKAGES else DEPENDENCY_KEYS[module])
    assert declared - keys <= RUN_BY_NAME.get(package, set()), \
        f"{package}'s package.xml declares what it does not import: {declared - keys}"
    assert keys <= declared, f"{package} imports but package.xml lacks {keys - declared}"


def test_a_license_file_matches_the_package_xml_license():
    text = (ROOT / "LICENSE").read_text()
    for package in PACKAGES:
        license_ = ET.parse(ROOT / "src" / package / "package.xml").getroot().findtext("license")
        assert license_ == "Apache-2.0"
        assert "Apache License" in text and "Version 2.0, January 2004" in text


def manifest() -> set[str]:
    return {line.strip() for line in MANIFEST.read_text().splitlines()
            if line.strip() and not line.startswith("#")}


def test_the_docs_name_only_installed_share_files():
    """What the README and docs/ say share/ holds (a file, or a folder of files) is installed."""
    readme = "\n".join(path.read_text() for path in [ROOT / "README.md",
                                                     *sorted((ROOT / "docs").glob("*.md"))])
    named = set(re.findall(r"share/(flm_\w+/[\w./-]+\w)", readme))
    assert named, "the docs say what share/ holds"
    folders = {"/".join(f.split("/")[:k]) for f in manifest() for k in range(2, f.count("/") + 1)}
    assert named <= manifest() | folders, named - manifest() - folders
    # and every file the README points at in the sources is one that gets installed
    for source in set(re.findall(r"src/(flm_\w+)/((?:config|launch|security)/[\w.-]+\w)",
                                 readme)):
        assert "/".join(source) in manifest(), source


#: the modules that may use rclpy, directly or through another flm module: nodes, the node
#: helpers of flm_common, message encoders and the commands and studies that run nodes or
#: encode messages. Everything else is a pure core, tested without DDS.
ROS_SIDE = {
    "flm_common": {"device_node", "diagnostics", "hub_interface", "message_templates",
                   "node_main", "ros_parameters", "ros_qos"},
    "flm_driver": {"hub_driver_node"},
    "flm_sensors": {"daq_node"},
    "flm_sim": {"twin.node", "twin.messages", "twin.bag", "commands.emulate",
                "commands.simulate", "commands.study", "control.node"},
    "flm_analysis": {"recorder_node", "replay_node", "compare_node", "demo_command",
                     "bag_commands",
                     "against_twin", "twin_study"},
    "flm_bringup": {"move_client", "bringup_command", "view_command"},
}


def module_name(package: str, path: Path) -> str:
    """``package.sub.module`` of a file of the package (a subpackage's ``__init__``: the
    subpackage)."""
    parts = path.relative_to(ROOT / "src" / package / package).with_suffix("").parts
    return ".".join((package, *(parts[:-1] if parts[-1] == "__init__" else parts)))


def _imported(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """The import statements of a module at any depth of its code, but those under ``if
    TYPE_CHECKING:`` (never run: not an import of the running code)."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            found.append(node)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def module_imports() -> dict[str, set[str]]:
    """Each flm module (``package.sub.module``) and what it imports, at any depth of its code:
    modules, and for ``from X import name`` the module ``X.name`` where that is one."""
    paths = {module_name(package, path): path for package in PACKAGES
             for path in sorted((ROOT / "src" / package / package).rglob("*.py"))}
    out = {}
    for name, path in paths.items():
        found = set()
        for node in _imported(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {alias.name for alias in node.names}
            elif node.level == 0 and node.module:
                found.add(node.module)
                found |= {f"{node.module}.{alias.name}" for alias in node.names} & paths.keys()
        out[name] = found
    return out


def test_no_module_imports_itself_through_others():
    """No import circle among flm's modules (a function-level import counts: it runs), so that
    each room can be read, tested and moved from the bottom up."""
    imports = module_imports()
    graph = {m: {x for x in found if x in imports and x != m} for m, found in imports.items()}
    # Tarjan's strongly connected components: any of two or more modules is a circle
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    assert not circles, f"import circles: {circles}"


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
    for core in ("flm_driver.hub_supervisor", "flm_sensors.daq_reader", "flm_sim.twin.pacer",
                 "flm_analysis.recording", "flm_common.bag.reader",
                 "flm_common.lifecycle_states", "flm_common.health"):
        assert core in imports and core not in ros, core


@pytest.mark.parametrize("package", PACKAGES)
def test_each_module_names_its_public_api(package):
    """Every module says what it exports (``__all__``), and each name in it exists."""
    missing = []
    for path in sorted((ROOT / "src" / package / package).rglob("*.py")):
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
            if isinstance(node, ast.Assign):  # NAME = ... and A, B = ...
                defined |= {n.id for t in node.targets for n in ast.walk(t)
                            if isinstance(n, ast.Name)}
            elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                defined.add(node.target.id)
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                defined |= {(a.asname or a.name).split(".")[0] for a in node.names}
        assert set(names) <= defined, f"{path.name}: {sorted(set(names) - defined)}"
    assert not missing, f"{package}: modules without __all__: {missing}"
