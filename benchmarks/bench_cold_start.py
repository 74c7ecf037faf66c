"""Cold start on a fresh clone: `git clone` of this repository's HEAD into a temporary folder,
`make env` there (its own venv, the kernels compiled), then the first `twin`'s first laser
message and the first `flm modes`, each against the 2 s limit; the lab PC's way too: the
README's layout (a clone in flm_ws/src/flm) built with the README's `colcon build
--symlink-install` (the clone's venv's colcon standing in for /opt/ros), and the first `twin`
of the sourced install against the same limit; and, in the same run, the first `twin` of the
venv with its kernel cache deleted (what a start cost before the set-up compiled the
kernels)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from common import ROOT, save

LIMIT_S = 2.0


def first_laser_s(command: list[str], env: dict[str, str], cwd: Path | None = None,
                  timeout: float = 180.0) -> float:
    """Seconds from starting ``command`` (a `twin`) to the first laser/tip message here."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import Range

    from flm_common import contract
    from flm_common.ros_qos import qos_profile

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(env["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("cold_start_listener", context=context)
    got = threading.Event()
    node.create_subscription(Range, contract.TOPIC_LASER_TIP.name, lambda m: got.set(),
                             qos_profile(contract.TOPIC_LASER_TIP))
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.01)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    # the listener is up and discovering before the twin starts
    time.sleep(1.0)
    start = time.monotonic()
    proc = subprocess.Popen(command, env=env, cwd=cwd, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        if not got.wait(timeout):
            raise RuntimeError(f"no laser message within {timeout} s")
        return time.monotonic() - start
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        stop.set()
        thread.join(timeout=5)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def main() -> int:
    work = Path(tempfile.mkdtemp(prefix="flm-cold-"))
    try:
        clone = work / "flm"
        subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
        env = {k: v for k, v in os.environ.items() if not k.startswith(("VIRTUAL_ENV", "NUMBA"))}
        env.update(ROS_DOMAIN_ID=str(90 + os.getpid() % 10),
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        start = time.monotonic()
        made = subprocess.run(["make", "-s", "env"], cwd=clone, env=env, capture_output=True,
                              text=True)
        if made.returncode != 0:
            raise RuntimeError(f"make env failed on the fresh clone:\n{made.stderr[-3000:]}")
        make_env_s = time.monotonic() - start
        python = clone / ".venv" / "bin" / "python"
        twin_s = first_laser_s([str(python.parent / "twin")], env)
        # the lab PC: the README's layout and build line, then the first twin of the install
        workspace = work / "flm_ws"
        subprocess.run(["git", "clone", "--quiet", str(ROOT), str(workspace / "src" / "flm")],
                       check=True)
        lab_env = dict(env, PATH=f"{python.parent}{os.pathsep}{env['PATH']}")
        start = time.monotonic()
        built = subprocess.run(["bash", "-c", "colcon build --symlink-install"], cwd=workspace,
                               env=lab_env, capture_output=True, text=True)
        if built.returncode != 0:
            raise RuntimeError(f"colcon build failed:\n{built.stdout[-3000:]}")
        colcon_s = time.monotonic() - start
        lab_twin_s = first_laser_s(["bash", "-c", "source install/setup.bash && exec "
                                    "install/flm_sim/lib/flm_sim/twin"], lab_env, workspace)
        start = time.monotonic()
        subprocess.run([str(python.parent / "flm"), "modes"], cwd=work, env=env, check=True,
                       stdout=subprocess.DEVNULL)
        modes_s = time.monotonic() - start
        # flm --help loads no verb (one entry point a verb, loaded when it runs)
        start = time.monotonic()
        subprocess.run([str(python.parent / "flm"), "--help"], cwd=work, env=env, check=True,
                       stdout=subprocess.DEVNULL)
        help_s = time.monotonic() - start
        # numba's cache beside the kernels' module, wherever the package keeps it
        for path in (clone / "src" / "flm_sim" / "flm_sim").rglob("__pycache__/*.nb[ic]"):
            path.unlink()
        uncompiled_s = first_laser_s([str(python.parent / "twin")], env)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    save("cold_start", {"make_env_s": make_env_s, "first_laser_s": twin_s,
                        "first_modes_s": modes_s, "first_laser_uncompiled_s": uncompiled_s,
                        "colcon_build_s": colcon_s, "lab_pc_first_laser_s": lab_twin_s,
                        "flm_help_s": help_s})
    verdict = "met" if twin_s <= LIMIT_S and modes_s <= LIMIT_S else "NOT met"
    lab_verdict = "met" if lab_twin_s <= LIMIT_S else "NOT met"
    print(f"fresh clone: make env {make_env_s:.0f} s (venv, packages, kernels compiled)")
    print(f"first twin, first laser message: {twin_s:.2f} s (limit {LIMIT_S:g} s); first flm "
          f"modes: {modes_s:.2f} s (limit {LIMIT_S:g} s): {verdict}; flm --help {help_s:.2f} s")
    print(f"lab PC: colcon build --symlink-install {colcon_s:.0f} s (kernels compiled); the "
          f"first twin of the sourced install, first laser message: {lab_twin_s:.2f} s "
          f"(limit {LIMIT_S:g} s): {lab_verdict}")
    print(f"  the same first twin without the set-up's compile (cache deleted): "
          f"{uncompiled_s:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
