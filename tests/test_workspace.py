"""The workspace is lint-clean and builds with colcon as on a lab PC."""

import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("flm_driver", "flm_sensors", "flm_sim", "flm_analysis")


def test_ruff_is_clean():
    done = subprocess.run([sys.executable, "-m", "ruff", "check", str(ROOT)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.parametrize("package", PACKAGES)
def test_package_layout_is_ament_python(package):
    pkg = ROOT / "src" / package
    root = ET.parse(pkg / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == package
    assert root.find("export/build_type").text == "ament_python"
    for required in ("setup.py", "setup.cfg", f"resource/{package}", "config", "launch", "test",
                     f"{package}/__init__.py"):
        assert (pkg / required).exists(), required
    assert f"$base/lib/{package}" in (pkg / "setup.cfg").read_text()


def test_package_xml_depends_on_the_flm_packages_it_imports():
    for package in PACKAGES:
        root = ET.parse(ROOT / "src" / package / "package.xml").getroot()
        deps = {d.text for d in root.iter("exec_depend")}
        code = "\n".join(p.read_text() for p in (ROOT / "src" / package / package).rglob("*.py"))
        for other in PACKAGES:
            if other != package and (f"from {other}" in code or f"import {other}" in code):
                assert other in deps, f"{package} imports {other} but does not depend on it"


@pytest.mark.slow
def test_colcon_build_installs_executables_for_ros2_run(tmp_path):
    colcon = shutil.which("colcon")
    assert colcon, "colcon-common-extensions is part of requirements.txt"
    done = subprocess.run(
        [colcon, "--log-base", str(tmp_path / "log"), "build", "--base-paths", str(ROOT / "src"),
         "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install")],
        cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    install = tmp_path / "install"
    for package in PACKAGES:
        assert (install / package / "share" / package / "package.xml").exists()
        marker = install / package / "share" / "ament_index" / "resource_index" / "packages"
        assert (marker / package).exists()
    assert (install / "flm_analysis" / "lib" / "flm_analysis" / "flm").exists()
