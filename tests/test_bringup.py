"""flm bringup: the plan both launch files use, closed-by-default discovery, and a twin bringup
with its recorder from start to Ctrl-C (the bag closed) and after a node's crash."""

import dataclasses
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flm_bringup.bringup import network_environment, plan
from flm_common.bag.reader import open_bag

sys.path.insert(0, str(Path(__file__).parent))
from process_output import WatchedProcess
from ros_listener import Listener
from sensor_msgs.msg import Range, TimeReference

from flm_common import contract
from flm_common.stamps import header_stamp_ns

ROOT = Path(__file__).resolve().parents[1]


def test_rig_and_twin_plans_read_the_packages_yaml_and_record_last():
    rig = plan("rig", bag="b")
    assert [n.executable for n in rig] == ["hub_driver", "daq", "recorder"]
    assert rig[0].params_file.name == "hub_driver.yaml" and rig[0].params_file.exists()
    assert rig[1].params_file.name == "daq.yaml" and rig[-1].parameters == {"bag": "b"}
    assert [n.executable for n in plan("twin", record=False)] == ["twin"]


def test_a_config_dir_replaces_the_packages_files(tmp_path):
    (tmp_path / "twin.yaml").write_text("/**:\n  ros__parameters:\n    cable_pairs: 2\n")
    assert plan("twin", config_dir=tmp_path)[0].params_file == tmp_path / "twin.yaml"


def test_discovery_is_closed_by_default_and_domain_0_is_warned_about():
    env, warnings = network_environment(False, {"ROS_STATIC_PEERS": "10.0.0.2"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "ROS_STATIC_PEERS" not in env
    assert any("ROS_DOMAIN_ID is the default 0" in w for w in warnings)
    env, warnings = network_environment(True, {"ROS_DOMAIN_ID": "7"})
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE" not in env
    assert any("the network is open" in w for w in warnings)


@pytest.mark.slow
def test_twin_bringup_records_until_ctrl_c_and_closes_the_bag(ros_env, tmp_path):
    bag = tmp_path / "run"
    # the twin's clock starts once the recorder has subscribed to all of it
    proc = subprocess.Popen([shutil.which("flm"), "bringup", "twin", "--bag", str(bag),
                             "--set", "twin.autostart_move_at_s=1.0",
                             "--set", "twin.wait_for_subscribers_s=60"],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)

    spec = dataclasses.replace(contract.TOPIC_LASER_TIP, name="/flm/laser/tip")
    trigger = dataclasses.replace(contract.TOPIC_TRIGGER, name="/flm/trigger")
    listener = Listener([(spec, Range), (trigger, TimeReference)], name="bringup_watcher")
    try:
        # the move made and 3 s of lasers: what the bag must hold
        assert listener.wait_for(lambda m: len(m["/flm/trigger"]) >= 2
                                 and len(m["/flm/laser/tip"]) > 3000, 120.0)
    finally:
        listener.close()
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    contents = open_bag(bag)
    assert not contents.truncated
    from bag_readers import read_by_others

    counts = read_by_others(bag)  # rosbags and the mcap package read every message
    assert counts["/flm/laser/tip"] == contents.counts["laser/tip"]
    assert contents.counts["laser/tip"] > 2000 and contents.counts["trigger"] == 2
    assert any(t.startswith("/flm/") or t.startswith("laser") for t in contents.topics)


@pytest.mark.slow
def test_a_crashed_node_stops_the_others_cleanly(ros_env, tmp_path):
    bag = tmp_path / "run"
    proc = WatchedProcess([shutil.which("flm"), "bringup", "twin", "--bag", str(bag)],
                          env=ros_env)
    # the run under way: the recorder records and the twin publishes
    proc.err.wait_for("recording", 60.0)
    spec = dataclasses.replace(contract.TOPIC_LASER_TIP, name="/flm/laser/tip")
    lasers = Listener([(spec, Range)], name="crash_watcher")
    try:
        assert lasers.wait_for(lambda m: len(m[spec.name]) >= 1000, 60.0), proc.err.text()
    finally:
        lasers.close()
    twin_pid = None
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            continue
        if any(c.endswith(b"/twin") for c in cmd) and \
                int(stat.rsplit(")", 1)[1].split()[1]) == proc.proc.pid:
            twin_pid = int(pid)
    assert twin_pid is not None, "no twin child of the bringup"
    os.kill(twin_pid, signal.SIGKILL)  # the twin crashes
    proc.proc.wait(60)
    err = proc.stop()
    assert proc.returncode == 1
    assert "twin ended" in err and "stopping the others" in err
    assert not open_bag(bag).truncated  # the recorder closed its bag


@pytest.mark.slow
def test_flm_move_runs_a_move_of_its_own_and_prints_a_refusal(ros_env, tmp_path):
    # the first move at low speed of the rig checklist, from the venv: hub/trajectory, the
    # node's answer read from its log
    bag = tmp_path / "run"
    flm = shutil.which("flm")
    proc = subprocess.Popen([flm, "bringup", "twin", "--bag", str(bag)], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        def move(*args: str) -> subprocess.CompletedProcess:
            return subprocess.run([flm, "move", *args], env=ros_env, capture_output=True,
                                  text=True, timeout=60)

        done = move("--arm", "--target-deg", "10", "--duration", "0.5")
        assert done.returncode == 0, done.stdout + done.stderr
        assert "hub/trajectory: accepted: 0.000 -> 10.000 deg in 0.5 s" in done.stdout
        assert "the move is done" in done.stdout
        refused = move("--target-deg", "200", "--duration", "1")
        assert refused.returncode == 1
        assert "rejected: target 200.000 deg is outside the position limits" in refused.stdout
        half = move("--target-deg", "5")
        assert half.returncode == 2 and "give both" in half.stderr
    finally:
        proc.send_signal(signal.SIGINT)
        _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    # the bag has the move of 10 deg: its trigger's two edges
    assert open_bag(bag).counts["trigger"] == 2


@pytest.mark.parametrize(("args", "message"), [
    (["--repeat", "0"], "--repeat must be 1 to 1000"),
    (["--repeat", "3", "--no-wait"], "drop --no-wait"),
    (["--repeat", "3", "--pause", "-1"], "--pause must be 0 to 3600 s"),
    (["--repeat", "3", "--pause", "nan"], "--pause must be 0 to 3600 s"),
    (["--timeout", "0"], "--timeout must be more than 0 and at most 3600 s"),
    (["--discovery-timeout", "inf"], "--discovery-timeout must be more than 0"),
])
def test_flm_move_refuses_repeats_it_cannot_run_in_one_line(args, message):
    done = subprocess.run([shutil.which("flm"), "move", *args], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_flm_move_says_when_it_finds_no_bringup_within_the_discovery_timeout(ros_env):
    """No hub in the namespace: flm move looks for hub/move for --discovery-timeout (not
    --timeout, the answer's wait), then says what to check, status 2."""
    started = time.monotonic()
    done = subprocess.run([shutil.which("flm"), "move", "--namespace", "nobody_here",
                           "--discovery-timeout", "1", "--timeout", "60"], env=ros_env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "no /nobody_here/hub/move service after 1 s: is `flm bringup` running" in done.stderr
    assert time.monotonic() - started < 30  # not the 60 s of --timeout


#: the launch files that start flm's nodes, and the rule their every Node follows
BRINGUP_LAUNCH_FILES = (ROOT / "src/flm_bringup/launch/bringup_common.py",
                        ROOT / "src/flm_sim/launch/twin.launch.py")


@pytest.mark.parametrize("path", BRINGUP_LAUNCH_FILES, ids=lambda p: p.parent.parent.name)
def test_every_node_a_bringup_launches_is_required(path):
    """launch and launch_ros are not on the package index: their rules are read from the
    files. Every launch_ros Node of a bringup has on_exit=[required(<its executable>)]
    (flm_common.launch_rules: its end stops the launch; a non-zero end makes `ros2 launch`
    exit 1; the rule itself is tested in flm_common/test/test_launch_rules.py)."""
    import ast

    nodes = [n for n in ast.walk(ast.parse(path.read_text()))
             if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "Node"]
    assert nodes
    for node in nodes:
        keywords = {k.arg: k.value for k in node.keywords}
        handlers = keywords.get("on_exit")
        if isinstance(handlers, ast.IfExp):
            # the plan's non-required nodes (the vibration controller) have none
            assert ast.unparse(handlers.test) == "s.required", ast.unparse(node)
            assert isinstance(handlers.orelse, ast.List) and not handlers.orelse.elts
            handlers = handlers.body
        assert isinstance(handlers, ast.List) and len(handlers.elts) == 1, ast.unparse(node)
        handler = handlers.elts[0]
        assert isinstance(handler, ast.Call) and handler.func.id == "required"
        named = ast.unparse(handler.args[0])
        assert named in (ast.unparse(keywords["executable"]), "s.executable") or \
            named == repr(ast.literal_eval(keywords["executable"])), ast.unparse(node)


def test_only_the_vibration_controller_is_not_required(tmp_path):
    """Its end is ridden out (the hub falls back to its own curve): every other node of a
    bringup, with or without it, stops the launch when it ends."""
    from flm_bringup.bringup import plan

    gains = tmp_path / "gains.yaml"
    gains.write_text("/**/vibration_controller:\n  ros__parameters:\n    lqg.rate_hz: 500.0\n")
    for kind in ("rig", "twin"):
        nodes = plan(kind, controller=gains)
        assert {n.executable for n in nodes if not n.required} == {"vibration_controller"}
        hub = nodes[0]
        assert hub.parameters["stream.enabled"] == "true"
        assert all(n.required for n in plan(kind))
    bad = tmp_path / "bad.yaml"
    bad.write_text("twin:\n  ros__parameters:\n    cable_pairs: 1\n")
    with pytest.raises(Exception, match=r"lqg\.rate_hz"):
        plan("twin", controller=bad)


def test_a_node_refusing_its_parameter_file_ends_the_bringup_with_status_1(ros_env, tmp_path):
    """A twin.yaml keyed `twin:` (rcl applies it only in the root namespace; the bringup runs
    in /flm): the twin refuses it and exits 1, and so does the bringup, saying which node."""
    (tmp_path / "twin.yaml").write_text("twin:\n  ros__parameters:\n    cable_pairs: 2\n")
    done = subprocess.run([shutil.which("flm"), "bringup", "twin", "--no-record",
                           "--config-dir", str(tmp_path)], env=ros_env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 1, done.stderr
    assert "has no entry for /flm/twin" in done.stderr
    assert "twin ended with exit status 1; stopping the others" in done.stderr


@pytest.mark.slow
def test_stopped_with_its_sources_the_recorder_keeps_what_they_send_after(ros_env, tmp_path):
    """As `ros2 launch` stops a bringup (SIGINT to every process, the recorder's no later than
    the sources'), the recorder records on until the sources have gone: here it is signalled
    first, the twin goes on publishing, and the bag holds every laser sample a listener got
    from the twin, those after the recorder's signal included; the recorder then closes by
    itself, status 0."""
    from process_output import OutputWatcher

    bag = tmp_path / "run"
    spec = dataclasses.replace(contract.TOPIC_LASER_TIP, name="/flm/laser/tip")
    listener = Listener([(spec, Range)], name="stop_watcher", raw=True)
    recorder = subprocess.Popen([shutil.which("recorder"), "--ros-args", "-r", "__ns:=/flm",
                                 "-p", f"bag:={bag}"], env=ros_env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
    said = OutputWatcher(recorder.stderr)
    twin = subprocess.Popen([shutil.which("twin"), "--ros-args", "-r", "__ns:=/flm",
                             "-p", "wait_for_subscribers_s:=60.0"], env=ros_env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert listener.wait_for(lambda m: len(m[spec.name]) >= 500, 120.0)
        recorder.send_signal(signal.SIGINT)
        said.wait_for("stop requested", 60.0)
        after = len(listener.messages[spec.name])
        assert listener.wait_for(lambda m: len(m[spec.name]) >= after + 500, 60.0)
        twin.send_signal(signal.SIGINT)
        assert twin.wait(timeout=60) == 0
        assert recorder.wait(timeout=60) == 0, said.text()
    finally:
        for proc in (twin, recorder):
            if proc.poll() is None:
                proc.kill()
        listener.close()
    got = {header_stamp_ns(m) for m in listener.messages[spec.name]}
    _, rows = open_bag(bag).raw("laser/tip")
    in_bag = {header_stamp_ns(r) for r in rows}
    assert len(got) >= after + 500 and got <= in_bag, \
        f"{len(got - in_bag)} of the twin's samples are not in the bag"


class AnswerLostHub:
    """A hub node (named twin, in /flm) whose hub/move runs (hub/moving rises, then falls, and
    its status follows) but whose answer never comes: what a client sees when rmw_fastrtps
    drops a response ("client will not receive response", ros2/rmw_fastrtps#842)."""

    def __init__(self, moves: bool, results: bool = False):
        import threading

        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.executors import MultiThreadedExecutor
        from std_msgs.msg import Bool
        from std_srvs.srv import Trigger

        from flm_common.ros_qos import qos_profile

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("twin", namespace="/flm", context=self.context)
        moving = self.node.create_publisher(Bool, contract.TOPIC_HUB_MOVING.name,
                                            qos_profile(contract.TOPIC_HUB_MOVING))
        status = self.node.create_publisher(DiagnosticArray, contract.TOPIC_DIAGNOSTICS.name,
                                            qos_profile(contract.TOPIC_DIAGNOSTICS))
        results_pub = self.node.create_publisher(DiagnosticArray, contract.TOPIC_HUB_RESULT.name,
                                                 qos_profile(contract.TOPIC_HUB_RESULT))
        self.release = threading.Event()

        def done() -> None:
            moving.publish(Bool(data=False))

        def report() -> None:  # as a hub node does, every second (here faster)
            status.publish(DiagnosticArray(status=[DiagnosticStatus(
                level=DiagnosticStatus.OK, name="/flm/twin: twin", message="running")]))

        self.node.create_timer(0.2, report, callback_group=ReentrantCallbackGroup())

        def on_move(request, response):
            if results:  # what hub_driver and the twin publish for each request
                outcome = DiagnosticArray(status=[DiagnosticStatus(
                    level=DiagnosticStatus.OK, name="hub/move", hardware_id="twin",
                    message="accepted: 0.000 -> 45.000 deg in 1 s")])
                outcome.header.stamp = self.node.get_clock().now().to_msg()
                results_pub.publish(outcome)
            if moves:
                moving.publish(Bool(data=True))
                threading.Timer(0.5, done).start()
            self.release.wait(120.0)  # the answer that never reaches the client
            return response

        self.node.create_service(Trigger, "hub/move", on_move,
                                 callback_group=ReentrantCallbackGroup())
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        self.executor.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while self.running:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        import rclpy

        self.release.set()
        self.running = False
        self.thread.join(timeout=10)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.mark.fault_drill
@pytest.mark.parametrize("moves", [True, False], ids=["moved", "did-not-move"])
def test_flm_move_tells_a_lost_answer_from_a_move_not_made(ros_env, moves):
    """hub/move's answer lost: flm move does not ask again (a move is not idempotent); after
    --timeout it reads hub/moving: risen, the move was accepted and is followed to its end
    (status 0); not risen, no move started, and it says why an answer can be
    lost (status 2, as for a service that cannot be reached)."""
    hub = AnswerLostHub(moves)
    try:
        done = subprocess.run([shutil.which("flm"), "move", "--timeout", "3"], env=ros_env,
                              capture_output=True, text=True, timeout=120)
    finally:
        hub.close()
    if moves:
        assert done.returncode == 0, done.stdout + done.stderr
        assert "no answer within 3 s, but hub/moving rose: the move was accepted" in done.stdout
        assert "the move is done" in done.stdout
    else:
        assert done.returncode == 2, done.stdout + done.stderr
        assert "did not answer within 3 s, and hub/moving did not rise: no move started" in \
            done.stderr
        assert "not yet discovered this client" in done.stderr


def test_flm_move_takes_a_lost_answers_outcome_from_hub_result(ros_env):
    """hub/move's answer lost, its outcome on hub/result (as hub_driver and the twin publish
    it): flm move reports that outcome, and follows the move to its end."""
    hub = AnswerLostHub(moves=True, results=True)
    try:
        done = subprocess.run([shutil.which("flm"), "move", "--timeout", "3"], env=ros_env,
                              capture_output=True, text=True, timeout=120)
    finally:
        hub.close()
    assert done.returncode == 0, done.stdout + done.stderr
    assert ("hub/move: no answer within 3 s; hub/result: accepted: 0.000 -> 45.000 deg in 1 s"
            in done.stdout)
    assert "the move is done" in done.stdout

