import sys
from glob import glob

from setuptools import find_packages, setup

package_name = "flm_analysis"
# colcon builds with `setup.py install` (or `develop` for --symlink-install, after reading
# data_files to link them): those put the `flm` launcher in bin/, which a sourced workspace has
# on PATH. pip builds a wheel instead, whose console script `flm` goes in the venv's bin/: the
# launcher is left out of wheels, so as not to stand in the console script's place.
WHEEL = any(command in sys.argv for command in ("bdist_wheel", "editable_wheel"))

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # PEP 561: the package is typed (mypy runs on it, `make lint`)
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*")),
        ("share/" + package_name + "/launch", glob("launch/*.py")),
        *([] if WHEEL else [("bin", ["scripts/flm"])]),
    ],
    # Runtime dependencies come from package.xml (rosdep) on a lab PC and from the workspace's
    # constraints.txt in a venv; listing them here would make setuptools check for pip metadata
    # that apt-installed ROS packages do not have.
    install_requires=["setuptools"],
    # what `colcon test` reads to run the package's tests with pytest (with package.xml's
    # test_depend python3-pytest for rosdep); without it colcon fell back to unittest: 0 tests
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    maintainer="flm maintainers",
    maintainer_email="flm@example.org",
    description="Record, replay and compare bags; the flm command line.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["flm = flm_analysis.cli:main",
                                      "recorder = flm_analysis.recorder_node:main",
                                      "replay = flm_analysis.replay_node:main",
                                      "compare = flm_analysis.compare_node:main"],
                  # `flm` verbs (cli.py): one entry point each, loaded only when it runs
                  "flm.verbs": ["demo = flm_analysis.demo_command:register",
                                "compare = flm_analysis.bag_commands:register_compare",
                                "info = flm_analysis.bag_commands:register_info",
                                "reindex = flm_analysis.bag_commands:register_reindex",
                                "calibrate = flm_analysis.calibrate_command:register"]},
)
