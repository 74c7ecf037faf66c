from glob import glob

from setuptools import find_packages, setup

package_name = "flm_driver"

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
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    # Runtime dependencies come from package.xml (rosdep) on a lab PC and from the workspace's
    # constraints.txt in a venv; listing them here would make setuptools check for pip metadata
    # that apt-installed ROS packages do not have.
    install_requires=["setuptools"],
    # what `colcon test` reads to run the package's tests with pytest (with package.xml's
    # test_depend python3-pytest for rosdep); without it colcon fell back to unittest: 0 tests
    extras_require={"test": ["pytest", "hypothesis"]},
    zip_safe=True,
    maintainer="flm maintainers",
    maintainer_email="flm@example.org",
    description="The H54 servo hub over RS485, the 3-4-5 move, its shapers and the hub interface.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["hub_driver = flm_driver.hub_driver_node:main"]},
)
