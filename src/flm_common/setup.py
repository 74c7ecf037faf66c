from setuptools import find_packages, setup

package_name = "flm_common"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # PEP 561: the package is typed (mypy runs on it, `make lint`)
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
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
    description="The shared layer of flm: the interface contract, parameters, node helpers, "
                "QoS, clocks, CDR and message templates, bag writing.",
    license="Apache-2.0",
    # `flm` verbs (flm_analysis/cli.py): one entry point each, loaded only when it runs
    entry_points={"flm.verbs": ["contract = flm_common.contract_command:register"]},
)
