from glob import glob

from setuptools import find_packages, setup

package_name = "flm_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # PEP 561: the package is typed (mypy runs on it, `make lint`)
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.py")),
        ("share/" + package_name + "/security", glob("security/*.xml")),
        ("share/" + package_name + "/urdf", glob("urdf/*.urdf")),
        ("share/" + package_name + "/rviz", glob("rviz/*.rviz")),
        ("share/" + package_name + "/layouts", glob("layouts/*.xml") + glob("layouts/*.json")),
    ],
    # Runtime dependencies come from package.xml (rosdep) on a lab PC and from the workspace's
    # constraints.txt in a venv (see flm_driver/setup.py).
    install_requires=["setuptools"],
    # what `colcon test` reads to run the package's tests with pytest (with package.xml's
    # test_depend python3-pytest for rosdep); without it colcon fell back to unittest: 0 tests
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    maintainer="flm maintainers",
    maintainer_email="flm@example.org",
    description="The rig's bringup: launch files, the bringup plan, the security policy, the "
                "robot description, viewer layouts, flm move and flm view.",
    license="Apache-2.0",
    # flm's commands (flm_analysis/cli.py): bringup, move, security-policy
    # `flm` verbs (flm_analysis/cli.py): one entry point each, loaded only when it runs
    entry_points={"flm.verbs": ["bringup = flm_bringup.bringup_command:register_bringup",
                                "move = flm_bringup.bringup_command:register_move",
                                "security-policy = flm_bringup.bringup_command:"
                                "register_security_policy",
                                "view = flm_bringup.view_command:register_view"]},
)
