"""The bringup's one plan: which nodes run for the rig and for the twin, with which YAML files
and parameters. ``rig.launch.py`` / ``twin.launch.py`` (lab PC) and ``flm bringup`` (venv, where
``ros2 launch`` does not exist) both build from :func:`plan`, so they cannot drift apart. The
supervisor here runs a plan as processes: Ctrl-C or SIGTERM stops the sources first and the
recorder last (so the bag is closed with everything), and a node that dies stops the others
cleanly. Discovery stays on this host unless opened on purpose. Pure (no rclpy)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from flm_bringup.security_policy import enclave_path, security_enabled
from flm_common.clock import SYSTEM_CLOCK, Clock
from flm_common.launch_rules import exit_outcome
from flm_common.resources import find_executable, installed_executable, node_config
from flm_common.rig_setup import SetupError, load_setup
from flm_common.robot_description import urdf

__all__ = [
    "KINDS",
    "NO_DESCRIPTION",
    "ROBOT_STATE_PUBLISHER",
    "STOP_TIMEOUT_S",
    "NodeSpec",
    "Supervisor",
    "network_environment",
    "plan",
    "robot_state_publisher_available",
]

KINDS = ("rig", "twin")
STOP_TIMEOUT_S = 15.0
#: ROS's node that turns joint_states and the robot description into TF (the lab PC's
#: ros-jazzy-robot-state-publisher; not in the venv)
ROBOT_STATE_PUBLISHER = "robot_state_publisher"
#: what a bringup says when it is not installed
NO_DESCRIPTION = ("robot_state_publisher is not installed: no TF from joint_states (on the lab "
                  "PC: sudo apt install ros-jazzy-robot-state-publisher); going on without it")


def robot_state_publisher_available() -> bool:
    """Whether robot_state_publisher is installed (the bringup then starts it with the URDF)."""
    return installed_executable(ROBOT_STATE_PUBLISHER, ROBOT_STATE_PUBLISHER) is not None


@dataclass(frozen=True)
class NodeSpec:
    """One node of a bringup: package, executable, parameter file and command-line parameters."""

    package: str
    executable: str
    params_file: Path | None
    parameters: dict[str, str] = field(default_factory=dict)
    #: topic remaps (from: to), e.g. robot_state_publisher's tf onto the global /tf
    remaps: dict[str, str] = field(default_factory=dict)
    #: its end stops the bringup (the sources, the recorder); the vibration controller's does
    #: not: the hub falls back to its own curve and the arm stays held, recorded
    required: bool = True

    def command(self, namespace: str, secure: bool = False) -> list[str]:
        """The command line; ``secure``: in the node's SROS2 enclave (security_policy)."""
        exe = (find_executable(self.package, self.executable)
               or str(Path(sys.executable).parent / self.executable))
        args = [exe, "--ros-args", "-r", f"__ns:=/{namespace.strip('/')}"]
        for source, target in self.remaps.items():
            args += ["-r", f"{source}:={target}"]
        if secure:
            args += ["--enclave", enclave_path(self.executable, namespace)]
        if self.params_file is not None:
            args += ["--params-file", str(self.params_file)]
        long = {k: v for k, v in self.parameters.items() if "\n" in v}
        if long:  # a document (the URDF) does not survive -p's YAML: a parameter file of its own
            args += ["--params-file", _parameter_file(long)]
        for key, value in self.parameters.items():
            if key not in long:
                args += ["-p", f"{key}:={value}"]
        return args


def _parameter_file(values: dict[str, str]) -> str:
    import tempfile

    import yaml

    with tempfile.NamedTemporaryFile("w", prefix="flm_params_", suffix=".yaml",
                                     delete=False) as f:
        yaml.safe_dump({"/**": {"ros__parameters": values}}, f)
    return f.name


def plan(kind: str, bag: str = "", record: bool = True, config_dir: Path | None = None,
         overrides: dict[str, dict[str, str]] | None = None,
         description: bool = False, setup: Path | None = None,
         controller: Path | None = None) -> list[NodeSpec]:
    """The nodes of a bringup, sources first, the recorder last. ``config_dir``: a folder with
    hub_driver.yaml / daq.yaml / twin.yaml to use instead of the packages' own; ``controller``:
    the vibration_controller with this gain file (flm control design), the hub's moves
    controlled (``stream.enabled``);
    ``description``: robot_state_publisher with the rig's URDF, so that joint_states becomes
    TF (on /tf and /tf_static, where RViz and Foxglove look); ``setup``: the rig's set-up
    file, checked here and given to the recorder (SetupError: it cannot be used)."""
    if kind not in KINDS:
        raise ValueError(f"bringup is one of {KINDS}, got {kind!r}")
    overrides = {node: dict(values) for node, values in (overrides or {}).items()}
    if setup is not None:
        if kind != "rig":
            raise SetupError("--setup is the rig's: the twin's set-up is its own parameters "
                             "(twin.cable_pairs, twin.payload_kg, ...), stored with its bags")
        load_setup(setup)
        overrides.setdefault("recorder", {})["setup"] = str(Path(setup).resolve())

    def params(package: str, name: str) -> Path:
        return node_config(package, name, config_dir)

    if kind == "rig":
        nodes = [NodeSpec("flm_driver", "hub_driver", params("flm_driver", "hub_driver"),
                          overrides.get("hub_driver", {})),
                 NodeSpec("flm_sensors", "daq", params("flm_sensors", "daq"),
                          overrides.get("daq", {}))]
    else:
        nodes = [NodeSpec("flm_sim", "twin", params("flm_sim", "twin"),
                          overrides.get("twin", {}))]
    if controller is not None:
        if not Path(controller).is_file():
            raise SetupError(f"the controller's gain file {controller} does not exist (flm "
                             "control design writes one)")
        controller_rate_hz(Path(controller))  # a gain file, or SetupError
        hub = nodes[0]
        # the hub keeps its own rate: each cycle drives the newest streamed setpoint (two of
        # its cycles without one, 8 ms at 250 Hz, is a stopped controller: a 500 Hz hub fell
        # back on the emulated DAQ's delivery jitter)
        nodes[0] = NodeSpec(hub.package, hub.executable, hub.params_file,
                            {**hub.parameters, "stream.enabled": "true"}, hub.remaps)
        rate = hub.parameters.get("control_rate_hz")
        nodes.append(NodeSpec("flm_sim", "vibration_controller", Path(controller).resolve(),
                              {**({"hub_rate_hz": rate} if rate else {}),
                               **overrides.get("vibration_controller", {})}, required=False))
    if description:
        nodes.append(NodeSpec(ROBOT_STATE_PUBLISHER, ROBOT_STATE_PUBLISHER, None,
                              {"robot_description": urdf()},
                              {"tf": "/tf", "tf_static": "/tf_static"}))
    if record:
        nodes.append(NodeSpec("flm_analysis", "recorder", None,
                              {"bag": bag, **overrides.get("recorder", {})} if bag
                              else overrides.get("recorder", {})))
    return nodes


def controller_rate_hz(path: Path) -> float:
    """The control rate a gain file of flm control design was designed for [Hz]
    (SetupError if it is not one)."""
    from flm_common.parameter_files import read_parameter_file

    try:
        data = read_parameter_file(path)
        for entry in data.values():
            rate = entry.get("ros__parameters", {}).get("lqg.rate_hz")
            if rate is not None:
                return float(rate)
    except (OSError, ValueError, AttributeError) as exc:
        raise SetupError(f"{path} is not a controller's gain file: {exc}") from exc
    raise SetupError(f"{path} has no lqg.rate_hz: not a gain file of flm control design")


def network_environment(open_network: bool, env: dict[str, str] | None = None
                        ) -> tuple[dict[str, str], list[str]]:
    """The environment the nodes run in, and warnings for the user. Closed by default:
    discovery on this host only, so no other machine on the lab's network can see or command
    the rig; ``open_network`` leaves the user's ROS settings as they are."""
    env = dict(os.environ if env is None else env)
    warnings = []
    if not open_network:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env.pop("ROS_STATIC_PEERS", None)
    else:
        warnings.append("the network is open: any host with the same ROS_DOMAIN_ID can "
                        "command the rig (see docs/security.md)")
    if env.get("ROS_DOMAIN_ID", "0") in ("", "0"):
        warnings.append("ROS_DOMAIN_ID is the default 0: every ROS 2 graph on the network "
                        "shares it; export ROS_DOMAIN_ID to a number of your own (1-101)")
    return env, warnings


class Supervisor:
    """Runs a plan's nodes as processes; :meth:`wait` until Ctrl-C, SIGTERM or a node dies."""

    def __init__(self, nodes: Sequence[NodeSpec], namespace: str, env: dict[str, str],
                 clock: Clock = SYSTEM_CLOCK) -> None:
        self.nodes = list(nodes)
        self.clock = clock
        self.namespace = namespace
        self.env = env
        self.procs: list[subprocess.Popen[bytes]] = []
        self._stop = False

    def start(self) -> None:
        """Start every node of the plan, in order."""
        for node in self.nodes:
            # a session of its own: the terminal's Ctrl-C reaches the supervisor only, which
            # then stops the nodes in order
            self.procs.append(subprocess.Popen(
                node.command(self.namespace, security_enabled(self.env)), env=self.env,
                start_new_session=True))

    def _on_signal(self, signum: int, frame: object) -> None:
        self._stop = True

    def wait(self) -> int:
        """Until Ctrl-C / SIGTERM or a node's end, then every node stopped in order: the exit
        status of :func:`exit_outcome` (1 when a node ended non-zero, by itself or while
        stopping)."""
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        code = 0
        try:
            ended: set[str] = set()
            while not self._stop:
                dead = [(n, p) for n, p in zip(self.nodes, self.procs, strict=True)
                        if p.poll() is not None and n.executable not in ended]
                for node, proc in dead:
                    if not node.required:
                        # the controller: said once, the rest runs on (the hub falls back)
                        ended.add(node.executable)
                        print(f"flm bringup: {node.executable} ended (status "
                              f"{proc.returncode}); the others run on", file=sys.stderr)
                dead = [(n, p) for n, p in dead if n.required]
                if dead:
                    for node, proc in dead:
                        status, text = exit_outcome(node.executable, proc.returncode, False)
                        print(f"flm bringup: {text}", file=sys.stderr)
                        code = max(code, status)
                    break
                self.clock.sleep(0.1)
        finally:
            code = max(code, self.stop())
            for s, handler in old.items():
                signal.signal(s, handler)
        return code

    def stop(self) -> int:
        """Sources first, the recorder last: each gets SIGINT, then SIGKILL if it hangs; 1
        when one of those it stopped did not stop cleanly (exit_outcome), else 0."""
        code = 0
        for node, proc in zip(self.nodes, self.procs, strict=True):
            if proc.poll() is not None:
                continue
            try:
                proc.send_signal(signal.SIGINT)
                proc.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            status, text = exit_outcome(node.executable, proc.returncode, True)
            if status:
                print(f"flm bringup: {text}", file=sys.stderr)
            code = max(code, status)
        return code
