import filecmp
import os
import shutil
import subprocess
import sys
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.develop import develop
from setuptools.command.install import install

package_name = "flm_sim"


def compile_kernels(where):
    """The twin's physics kernels compiled into the numba cache of the flm_sim that ``where``
    holds (flm_sim/physics/kernel_cache.py), so that the first `twin` publishes at once; run from
    ``where`` (`-m` puts the working folder first on the path). FLM_SKIP_PRECOMPILE=1 leaves
    them to the first run."""
    if os.environ.get("FLM_SKIP_PRECOMPILE"):
        return
    path = os.pathsep.join(p for p in (where, os.environ.get("PYTHONPATH")) if p)
    done = subprocess.run([sys.executable, "-m", "flm_sim.physics.kernel_cache"],
                          env={**os.environ, "PYTHONPATH": path}, cwd=where, check=False)
    if done.returncode != 0:
        print("flm_sim: the kernels were not compiled ahead; the first run compiles them",
              file=sys.stderr)


class InstallAndCompile(install):
    """`colcon build` (setup.py install) also compiles the kernels into the installed
    package's numba cache."""

    def run(self):
        super().run()
        if not os.environ.get("FLM_SKIP_PRECOMPILE"):
            self._reuse_source_cache()
        compile_kernels(self.install_lib)

    def _reuse_source_cache(self):
        """numba's cache of this very source, made on this machine (by `make env`, a run from
        the source tree): copied beside the installed modules, it spares the compile. numba
        itself checks each entry (the source's size and time, numba's version, this CPU) and
        compiles what does not match."""
        source = Path(__file__).resolve().parent / package_name
        installed = Path(self.install_lib) / package_name
        for cached in sorted(source.rglob("__pycache__/*.nb[ic]")):
            folder = cached.parent.parent.relative_to(source)  # the subpackage: physics/
            module = folder / (cached.name.split(".")[0] + ".py")
            if (installed / module).exists() and filecmp.cmp(source / module,
                                                             installed / module, shallow=False):
                (installed / folder / "__pycache__").mkdir(exist_ok=True)
                shutil.copy2(cached, installed / folder / "__pycache__" / cached.name)


class DevelopAndCompile(develop):
    """`colcon build --symlink-install` runs setup.py develop, not install, from the build
    folder that holds the package's sources as symlinks (and that colcon then puts on
    PYTHONPATH): the kernels are compiled there, where the twin will import them from (a
    symlink build skipped the install step's compile, and the first `ros2 run flm_sim twin`
    published after 61-115 s)."""

    def run(self):
        super().run()
        compile_kernels(os.getcwd())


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
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    maintainer="flm maintainers",
    maintainer_email="flm@example.org",
    description="The finite-segment twin of the cable-stiffened link and the paper's analyses.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["twin = flm_sim.twin.node:main",
                            "vibration_controller = flm_sim.control.node:main"],
        # `flm` verbs (flm_analysis/cli.py): one entry point each, loaded only when it runs
        "flm.verbs": ["modes = flm_sim.commands.analyses:register_modes",
                      "attach = flm_sim.commands.analyses:register_attach",
                      "buckling = flm_sim.commands.analyses:register_buckling",
                      "linearize = flm_sim.commands.linearize:register",
                      "shape = flm_sim.commands.shape:register",
                      "simulate = flm_sim.commands.simulate:register",
                      "emulate = flm_sim.commands.emulate:register",
                      "sweep = flm_sim.commands.sweep:register",
                      "identify = flm_sim.commands.identify:register",
                      "control = flm_sim.commands.control:register",
                      "study = flm_sim.commands.study:register"],
    },
    cmdclass={"install": InstallAndCompile, "develop": DevelopAndCompile},
)
