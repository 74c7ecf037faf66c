"""hub_driver through the real node and the real SDK against an emulated H54 on a
pseudo-terminal: the lifecycle, the contract topics, moves and their trigger, the rejections
(the twin's, word for word), each fault's reaction, and torque off on Ctrl-C.

The ``driver`` fixture runs the node's control loop and the emulated servo on one simulated
clock (flm_common.clock): the schedule, and so the counts and instants asserted, do not depend on
how busy the host is; the tests wait for conditions with deadlines in real time. Tests of
reconnecting after a lost adapter run on the system clock (the retry period is wall time)."""

import math
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger

from flm_common import contract
from flm_common.clock import SimulatedClock
from flm_common.move_validation import STOPPED
from flm_driver.hub_driver_node import HubDriverNode
from flm_driver.servo_emulator import EmulatedServo, ServoPty

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from in_process import InProcessNode
from ros_listener import Listener

TOPICS = [(contract.TOPIC_JOINT_STATES, JointState), (contract.TOPIC_HUB_REFERENCE, JointState),
          (contract.TOPIC_HUB_MOVING, Bool), (contract.TOPIC_DIAGNOSTICS, DiagnosticArray)]


#: how long a wait for a condition may take in real time on a loaded machine [s]
DEADLINE_S = 30.0


def in_process_driver(port, clock=None, **params):
    # the rate limit has its own test; here commands follow each other at once
    return InProcessNode(HubDriverNode, node_kwargs={"clock": clock} if clock else None,
                         port=str(port), **{"commands.min_interval_s": 0.0, **params})


def active_driver(port, clock=None, **params):
    """An in-process driver once autostart has it active. On a loaded host the first
    configure can miss the SDK's few-ms reply timeout (wall time, as on the rig); autostart
    then tries again every RECONNECT_PERIOD_S of the driver's clock, which a simulated clock
    is advanced by here while it waits. A driver that never comes up is closed, not left to
    answer the next test's service calls."""
    driver = in_process_driver(port, clock, **params)
    try:
        deadline = time.monotonic() + DEADLINE_S
        while driver.state != "active":
            assert time.monotonic() < deadline, \
                f"hub_driver never became active: {driver.node.last_error}"
            if clock is not None:
                clock.advance(0.1)
            time.sleep(0.05)
    except BaseException:
        driver.close()
        raise
    return driver


def wait_until(condition, what):
    deadline = time.monotonic() + DEADLINE_S
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.002)


def run_for(clock, seconds):
    """Until the simulated clock has advanced ``seconds`` (the loop drives it)."""
    end = clock.monotonic() + seconds
    wait_until(lambda: clock.monotonic() >= end, f"the loop to run {seconds} s of its time")


def arm(listener):
    """hub/enable true. rmw_fastrtps drops an answer when the server has not yet matched this
    client's reply reader (ros2/rmw_fastrtps#842; a loaded host, a new client): hub/enable is
    idempotent, so a lost answer is asked again, and a second "armed already" is the first's
    arming (what hub/result would say)."""
    for attempt in range(3):
        try:
            reply = listener.call(SetBool, "hub/enable", SetBool.Request(data=True))
        except AssertionError:
            if attempt == 2:
                raise
            continue
        assert reply.success and reply.message in (
            "torque on, armed", "armed already (torque on): nothing changed"), reply.message
        return


@pytest.fixture
def servo():
    s = EmulatedServo()
    pty = ServoPty([s])
    s.pty = pty
    yield s
    pty.close()


@pytest.fixture
def clock():
    return SimulatedClock()


@pytest.fixture
def sim_servo(clock):
    """The emulated servo on the simulated clock (its motion and its log's instants)."""
    s = EmulatedServo(clock=clock.monotonic)
    pty = ServoPty([s])
    s.pty = pty
    yield s
    pty.close()


@pytest.fixture
def listener():
    lst = Listener(TOPICS, name="hub_test_listener")
    yield lst
    lst.close()


@pytest.fixture
def driver(sim_servo, clock, listener):
    d = active_driver(sim_servo.pty.path, clock)
    try:
        arm(listener)
        yield d
    finally:
        d.close()


def diagnostics(listener):
    with listener.lock:
        msgs = [s for m in listener.messages["/diagnostics"] for s in m.status
                if s.name.startswith("hub_driver")]
    return msgs


def wait_idle(listener, timeout=DEADLINE_S, since=0):
    """Until a move seen on hub/moving after its ``since``-th message has ended (a test's
    second move: the first one's rise and fall already there, a loaded host delivering the
    second's late, it returned at once, before the move had been made)."""
    assert listener.wait_for(lambda m: len(m["hub/moving"]) > since and
                             not m["hub/moving"][-1].data and
                             any(b.data for b in m["hub/moving"][since:]), timeout)


def test_activation_is_disarmed_until_hub_enable_and_a_fault_disarms(servo, listener):
    driver = active_driver(servo.pty.path)
    try:
        assert driver.state == "active" and not servo.torque_on
        refused = listener.call(Trigger, "hub/move", Trigger.Request())
        assert not refused.success and "torque is off; call hub/enable" in refused.message
        assert len(servo.log.ports) == 0  # nothing moved, the trigger never rose
        arm(listener)
        assert servo.torque_on
        assert listener.call(Trigger, "hub/move", Trigger.Request()).success
        wait_until(lambda: servo.log.ports, "the move to start (the trigger rises)")
        # the listener has the move's hub/moving before the fault (a loaded host delivers it
        # late, not never)
        assert listener.wait_for(lambda m: any(msg.data for msg in m["hub/moving"]), DEADLINE_S)
        with servo.pty.locked():
            servo.raise_hardware_error(0x04)  # overheating: the servo turns torque off
        assert listener.wait_for(lambda m: any(
            s.level == DiagnosticStatus.ERROR for d in m["/diagnostics"] for s in d.status),
            DEADLINE_S)
        assert not driver.node.supervisor.controller.enabled  # disarmed
        refused = listener.call(Trigger, "hub/move", Trigger.Request())
        assert not refused.success and "in fault" in refused.message
        # arming again needs hub/reboot first
        again = listener.call(SetBool, "hub/enable", SetBool.Request(data=True))
        assert not again.success and "call hub/reboot" in again.message
        # hub/moving went False with the fault and never True again
        with listener.lock:
            moving = [m.data for m in listener.messages["hub/moving"]]
        assert moving[-1] is False and True not in moving[moving.index(True) + 1:]
    finally:
        driver.close()


@pytest.mark.fault_drill
def test_a_reboot_mid_move_says_the_move_ended_at_once(driver, sim_servo, clock, listener):
    """hub/moving stayed True 0.5 s after a mid-move reboot had lowered
    the trigger."""
    assert listener.call(Trigger, "hub/move", Trigger.Request()).success
    assert listener.wait_for(lambda m: any(b.data for b in m["hub/moving"]), DEADLINE_S)
    run_for(clock, 0.2)
    reply = listener.call(Trigger, "hub/reboot", Trigger.Request(), timeout=DEADLINE_S)
    assert reply.success, reply.message
    assert listener.wait_for(lambda m: not m["hub/moving"][-1].data, 2.0)


def test_autostart_configures_activates_and_publishes_the_contract(driver, sim_servo,
                                                                  listener):
    assert driver.state == "active"
    assert sim_servo.torque_on  # armed by the fixture
    assert listener.wait_for(lambda m: len(m["joint_states"]) >= 250, DEADLINE_S)
    with listener.lock:
        joints = list(listener.messages["joint_states"])
        moving = list(listener.messages["hub/moving"])
    assert all(list(j.name) == [contract.JOINT_NAME] for j in joints)
    # one state a control period (250 Hz), stamped when the servo was read
    stamps = [j.header.stamp.sec * 10**9 + j.header.stamp.nanosec for j in joints]
    assert np.abs(np.diff(stamps) - 4_000_000).max() <= 2  # ns, the grid's rounding
    assert moving and moving[-1].data is False
    assert listener.wait_for(lambda m: any(
        s.name.startswith("hub_driver") for d in m["/diagnostics"] for s in d.status),
        DEADLINE_S)
    status = diagnostics(listener)[-1]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.OK and values["lifecycle_state"] == "active"
    assert "53768" in values["model"] and float(values["input_voltage_v"]) == 24.0


@pytest.mark.fault_drill
def test_a_huge_trajectory_is_refused_by_its_size_unread(driver, listener):
    """a JointTrajectory of 10^6 points held the executor 11-13 s while
    rclpy converted it. Now its bytes are counted first; nothing bigger than
    MAX_TRAJECTORY_BYTES is converted, and the node goes on answering."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from flm_common.hub_interface import MAX_TRAJECTORY_BYTES
    from flm_common.ros_qos import qos_profile

    publisher = listener.node.create_publisher(JointTrajectory,
                                               contract.TOPIC_HUB_TRAJECTORY.name,
                                               qos_profile(contract.TOPIC_HUB_TRAJECTORY))
    wait_until(lambda: publisher.get_subscription_count() > 0, "the driver to subscribe")
    huge = JointTrajectory(joint_names=[contract.JOINT_NAME])
    huge.points = [JointTrajectoryPoint(positions=[0.1]) for _ in range(5000)]
    publisher.publish(huge)
    wait_until(lambda: driver.node.hub.refused_by_size == 1, "the size refusal")
    assert MAX_TRAJECTORY_BYTES < 5000 * 16
    reply = listener.call(Trigger, "hub/stop", Trigger.Request())
    assert reply.success


@pytest.mark.fault_drill
def test_a_burst_of_a_thousand_calls_is_answered_every_one(driver, listener):
    """1,000 service calls sent at once left 983-990 unanswered (the
    service's request queue held 10)."""
    from rclpy.qos import QoSProfile

    client = listener.node.create_client(Trigger, "hub/stop", qos_profile=QoSProfile(depth=1024))
    assert client.wait_for_service(timeout_sec=DEADLINE_S)
    futures = [client.call_async(Trigger.Request()) for _ in range(1000)]
    deadline = time.monotonic() + DEADLINE_S
    while not all(f.done() for f in futures) and time.monotonic() < deadline:
        time.sleep(0.05)
    answered = sum(f.done() for f in futures)
    assert answered == 1000
    assert all(f.result().success for f in futures)


@pytest.mark.fault_drill
def test_arming_again_during_a_move_changes_nothing_on_the_bus(driver, sim_servo, clock,
                                                              listener):
    """hub/enable true while armed used to hold the present position and
    drop the trigger for a cycle mid-move."""
    assert listener.call(Trigger, "hub/move", Trigger.Request()).success
    wait_until(lambda: sim_servo.log.ports, "the trigger to rise")
    run_for(clock, 0.3)
    writes = len(sim_servo.log.torque)
    reply = listener.call(SetBool, "hub/enable", SetBool.Request(data=True))
    assert reply.success and reply.message == "armed already (torque on): nothing changed"
    wait_idle(listener)
    run_for(clock, 0.1)
    assert [level for _, _, level in sim_servo.log.ports] == [1, 0]  # one rise, one fall
    (rise_t, _, _), (fall_t, _, _) = sim_servo.log.ports
    assert fall_t - rise_t == pytest.approx(1.0, abs=1e-9)
    assert len(sim_servo.log.torque) == writes


def test_hub_move_streams_the_move_with_its_trigger_and_reference(driver, sim_servo, clock,
                                                                  listener):
    reply = listener.call(Trigger, "hub/move", Trigger.Request())
    assert reply.success and reply.message == "accepted: 0.000 -> 45.000 deg in 1 s"
    wait_idle(listener)
    run_for(clock, 0.1)
    (rise_t, port, level), (fall_t, _, low) = sim_servo.log.ports
    assert (port, level, low) == (1, 1, 0)
    # exactly 250 periods of the schedule: the trigger fell with the setpoint at t = T
    assert fall_t - rise_t == pytest.approx(1.0, abs=1e-9)
    assert listener.wait_for(lambda m: len(m["hub/reference"]) >= 251, DEADLINE_S)
    with listener.lock:
        refs = list(listener.messages["hub/reference"])
        last = listener.messages["joint_states"][-1]
    # one per setpoint of the move: t = 0, 4 ms, ..., 1 s (the last one lowers the trigger)
    assert len(refs) == 251
    assert refs[0].position[0] == pytest.approx(0.0, abs=1e-3)
    assert max(r.velocity[0] for r in refs) == pytest.approx(1.875 * math.pi / 4, rel=0.01)
    assert last.position[0] == pytest.approx(math.pi / 4, abs=1e-4)


def twin_and_driver_rejections(call):
    """The same bad commands, as (success, message) pairs."""
    out = []
    out.append(call("move"))  # active but not armed
    out.append(call("enable", True))
    out.append(call("set", {"move.target_deg": 80.0}))
    out.append(call("move"))  # outside limits.max_deg = 60
    out.append(call("set", {"move.target_deg": 45.0, "move.duration_s": 0.3}))
    out.append(call("move"))  # too fast
    out.append(call("set", {"move.duration_s": 1.0}))
    out.append(call("move"))  # accepted
    out.append(call("move"))  # while moving
    out.append(call("stop"))
    out.append(call("stop"))
    out.append(call("enable", False))
    out.append(call("move"))  # torque off
    return [r for r in out if r is not None]


def caller(listener, node_name):
    from rcl_interfaces.srv import SetParameters

    def call(what, arg=None):
        if what == "set":
            req = SetParameters.Request(parameters=[
                Parameter(k, value=v).to_parameter_msg() for k, v in arg.items()])
            listener.call(SetParameters, f"/{node_name}/set_parameters", req)
            return None
        if what == "enable":
            r = listener.call(SetBool, "hub/enable", SetBool.Request(data=arg))
        else:
            with listener.lock:
                seen = len(listener.messages["hub/moving"])
            r = listener.call(Trigger, f"hub/{what}", Trigger.Request())
            if r.message.startswith(STOPPED):  # the next command once the hub has stopped
                assert listener.wait_for(lambda m: any(
                    not msg.data for msg in m["hub/moving"][seen:]), DEADLINE_S)
        return (r.success, r.message)

    return call


def test_hub_driver_shapes_a_move_for_the_mode_it_is_given(sim_servo, clock, listener):
    """move.shaper on hub_driver: with move.shaper_hz 0 (the twin's own modes) it refuses, as it
    has no model of the link; given the mode, its answer is the shaped move's, as the twin's;
    given a further mode (move.shaper_more_hz, as flm shape prints it), the convolved shaper's,
    both delays added."""
    d = active_driver(sim_servo.pty.path, clock, **{"move.shaper": "zvd"})
    try:
        arm(listener)
        call = caller(listener, "hub_driver")
        refused = call("move")
        call("set", {"move.shaper_hz": 2.15})
        with listener.lock:
            seen = len(listener.messages["hub/moving"])
        accepted = call("move")
        assert listener.wait_for(lambda m: any(msg.data for msg in m["hub/moving"][seen:])
                                 and not m["hub/moving"][-1].data, DEADLINE_S)
        call("set", {"move.target_deg": 0.0,  # back, shaped for two modes
                     "move.shaper_more_hz": [20]})  # an integer list, as YAML types `[20]`
        convolved = call("move")
    finally:
        d.close()
    assert refused == (False, "rejected: move.shaper zvd needs move.shaper_hz here (this node "
                              "has no model of the link; `flm shape --pairs P --payload KG` "
                              "prints the modes to give)")
    assert accepted == (True, "accepted: 0.000 -> 45.000 deg in 1.46512 s (the 1 s 3-4-5 move "
                              "with the zvd shaper at 2.15 Hz, zeta 0: +0.4651 s)")
    assert convolved[0], convolved
    assert convolved[1].startswith("accepted: 45.000 -> 0.000 deg in 1.51512 s")
    assert "zvd shaper at 2.15 Hz, zeta 0 and 20 Hz, zeta 0: +0.5151 s" in convolved[1]


@pytest.mark.slow
def test_bad_commands_get_the_twins_answers_word_for_word(servo, listener, ros_env):
    limits = {"limits.max_deg": 60.0, "limits.max_velocity_rad_s": 2.0}
    driver = active_driver(servo.pty.path, **limits)
    try:
        from_driver = twin_and_driver_rejections(caller(listener, "hub_driver"))
    finally:
        driver.close()
    args = [shutil.which("twin"), "--ros-args", "-p", "commands.min_interval_s:=0.0"]
    for k, v in limits.items():
        args += ["-p", f"{k}:={v}"]
    twin = subprocess.Popen(args, env=ros_env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        from_twin = twin_and_driver_rejections(caller(listener, "twin"))
    finally:
        twin.send_signal(signal.SIGINT)
        twin.wait(timeout=15)
    assert from_driver == from_twin
    assert [ok for ok, _ in from_driver] == [False, True, False, False, True, False, True, True,
                                             True, False]
    assert "torque is off; call hub/enable" in from_driver[0][1]  # active, not armed
    assert "outside the position limits" in from_driver[2][1]
    assert "exceeds the velocity limit" in from_driver[3][1]
    assert "already running" in from_driver[5][1]
    assert "torque is off" in from_driver[9][1]


def test_lost_replies_abort_the_move_and_report_the_fault(driver, sim_servo, clock, listener):
    servo = sim_servo
    listener.call(Trigger, "hub/move", Trigger.Request())
    run_for(clock, 0.2)
    servo.faults.drop_replies = 40  # 20 cycles with their retries: 80 ms of silence
    assert listener.wait_for(lambda m: any(
        s.level == DiagnosticStatus.ERROR and "without a reply" in s.message
        for d in m["/diagnostics"] for s in d.status), DEADLINE_S)
    wait_until(lambda: servo.log.ports[-1][2] == 0, "the trigger to fall")
    refused = listener.call(Trigger, "hub/move", Trigger.Request())
    assert not refused.success and "fault" in refused.message
    assert driver.state == "active"


@pytest.mark.fault_drill
def test_a_hardware_error_is_reported_and_reboot_clears_it(driver, sim_servo, clock, listener):
    servo = sim_servo
    listener.call(Trigger, "hub/move", Trigger.Request())
    run_for(clock, 0.3)
    with servo.pty.locked():
        servo.raise_hardware_error(0x04)
    assert listener.wait_for(lambda m: any(
        s.level == DiagnosticStatus.ERROR and "overheating" in s.message
        for d in m["/diagnostics"] for s in d.status), DEADLINE_S)
    wait_until(lambda: servo.log.ports[-1][2] == 0, "the trigger to fall")
    reboot = listener.call(Trigger, "hub/reboot", Trigger.Request())
    assert reboot.success and "call hub/enable" in reboot.message
    assert not servo.torque_on and servo.log.reboots >= 1
    assert listener.call(SetBool, "hub/enable", SetBool.Request(data=True)).success
    with listener.lock:
        since = len(listener.messages["hub/moving"])
    listener.call(Trigger, "hub/move", Trigger.Request())  # from where the error stopped it
    assert servo.torque_on
    wait_idle(listener, since=since)
    run_for(clock, 0.05)
    assert servo.log.goals[-1][1] == round(math.pi / 4 / servo.table.rad_per_pulse)


def test_an_unplugged_adapter_never_crashes_and_the_next_configure_recovers(servo, listener,
                                                                           tmp_path):
    link = tmp_path / "flm_servo"
    link.symlink_to(servo.pty.path)
    driver = active_driver(link, **{"latency_timer_ms": 1})
    try:
        arm(listener)
        assert listener.call(Trigger, "hub/move", Trigger.Request()).success
        wait_until(lambda: servo.log.ports, "the move to start (the trigger rises)")
        servo.pty.unplug()
        deadline = time.monotonic() + DEADLINE_S
        while driver.state != "unconfigured" and time.monotonic() < deadline:
            time.sleep(0.05)
        assert driver.state == "unconfigured"
        assert listener.wait_for(lambda m: any(
            s.level == DiagnosticStatus.ERROR and "bus failed" in s.message
            for d in m["/diagnostics"] for s in d.status), DEADLINE_S)
        # the adapter comes back (a new device behind the same name): autostart configures
        replacement = EmulatedServo()
        with ServoPty([replacement]) as pty:
            link.unlink()
            link.symlink_to(pty.path)
            deadline = time.monotonic() + DEADLINE_S
            while driver.state != "active" and time.monotonic() < deadline:
                time.sleep(0.05)
            assert driver.state == "active"  # by itself, and disarmed
            assert not replacement.torque_on
            arm(listener)
            assert listener.call(Trigger, "hub/move", Trigger.Request()).success
            driver.close()
            assert not replacement.torque_on
    finally:
        driver.close()


def test_a_configuration_beyond_the_servos_limits_is_refused(servo, listener):
    driver = in_process_driver(servo.pty.path, **{"limits.max_velocity_rad_s": 5.0})
    try:
        # (a loaded host may time the first configure out: autostart then tries again)
        wait_until(lambda: "Velocity Limit" in driver.node.last_error, "the limit's refusal")
        assert driver.state == "unconfigured"
        assert not servo.torque_on
    finally:
        driver.close()


def test_deactivate_lowers_the_trigger_and_turns_torque_off(driver, sim_servo, clock,
                                                           listener):
    servo = sim_servo
    listener.call(Trigger, "hub/move", Trigger.Request())
    run_for(clock, 0.3)
    driver.node.trigger_deactivate()
    assert driver.state == "inactive"
    assert not servo.torque_on and servo.port_level(1) == 0
    refused = listener.call(Trigger, "hub/move", Trigger.Request())
    assert not refused.success and "not active" in refused.message


def test_ctrl_c_mid_move_leaves_the_trigger_low_and_torque_off_across_processes(
        servo, listener, ros_env):
    proc = subprocess.Popen([shutil.which("hub_driver"), "--ros-args", "-p",
                             f"port:={servo.pty.path}"], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        arm(listener)
        assert listener.call(Trigger, "hub/move", Trigger.Request()).success
        # mid-move: the trigger is up (and the goal on its way), however slow this host is
        deadline = time.monotonic() + DEADLINE_S
        while servo.port_level(1) != 1 or servo.log.goals[-1][1] <= 0:
            assert time.monotonic() < deadline, "the move never started"
            time.sleep(0.005)
        assert servo.torque_on
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    # every accepted command is logged with its parameters
    assert "hub/enable true: torque on, armed" in err
    assert "hub/move: accepted: 0.000 -> 45.000 deg in 1 s" in err
    assert not servo.torque_on
    assert servo.port_level(1) == 0
    assert 0 < servo.log.goals[-1][1] < round(math.pi / 4 / servo.table.rad_per_pulse)


def test_commands_faster_than_the_limit_are_refused_but_stop_never_is(servo, listener):
    driver = active_driver(servo.pty.path, **{"commands.min_interval_s": 1.0})
    try:
        arm(listener)
        assert listener.call(Trigger, "hub/move", Trigger.Request()).success
        storm = [listener.call(Trigger, "hub/move", Trigger.Request()) for _ in range(20)]
        assert not any(r.success for r in storm)
        assert all("at most one per 1 s (parameter commands.min_interval_s)" in r.message
                   for r in storm)
        toggle = listener.call(SetBool, "hub/enable", SetBool.Request(data=False))
        assert not toggle.success and "hub/enable false" in toggle.message
        stopped = listener.call(Trigger, "hub/stop", Trigger.Request())
        assert stopped.success and stopped.message == "stopped; holding"
        assert driver.node.hub.gate.refused == 21
    finally:
        driver.close()


def test_with_no_servo_at_start_autostart_keeps_trying_and_comes_up_disarmed(tmp_path,
                                                                             listener):
    link = tmp_path / "flm_servo"  # nothing there yet: the adapter is plugged in later
    driver = in_process_driver(link)
    try:
        assert driver.state == "unconfigured"
        servo = EmulatedServo()
        with ServoPty([servo]) as pty:
            link.symlink_to(pty.path)
            deadline = time.monotonic() + DEADLINE_S
            while driver.state != "active" and time.monotonic() < deadline:
                time.sleep(0.05)
            assert driver.state == "active" and not servo.torque_on
            arm(listener)
            assert servo.torque_on
            driver.close()
    finally:
        driver.close()


def test_a_reply_lost_while_activating_is_tried_again_and_comes_up_disarmed(servo, listener):
    """autostart on a busy bus: configure answered, activation's first sync read lost (seen in a
    repeat run with the emulated servo on a loaded host). The driver goes back to unconfigured
    and tries again, as after a loss, instead of staying inactive for good."""
    servo.faults.drop_sync_reads = 3  # more than the activation's read and its one retry
    driver = in_process_driver(servo.pty.path)
    try:
        wait_until(lambda: driver.state == "active", "autostart to try again")
        assert servo.log.replies_dropped >= 2
        assert not servo.torque_on  # active, disarmed
        arm(listener)
        assert servo.torque_on
    finally:
        driver.close()


def test_lifecycle_states_and_publishers_follow_the_managed_node_services(sim_servo, clock,
                                                                          listener):
    """Driven the way `ros2 lifecycle set` drives it (the node's change_state service), the
    state the node acts on is what its get_state service answers (rcl's state machine, the
    other side), and its data topics exist only once configured and carry data only while
    active (lifecycle publishers)."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    driver = in_process_driver(sim_servo.pty.path, clock, autostart=False)
    try:
        get_state = listener.node.create_client(GetState, "hub_driver/get_state")
        assert get_state.wait_for_service(timeout_sec=DEADLINE_S), \
            listener.service_graph("hub_driver/get_state")

        def rcl_state():
            # a query, so asked again if its answer is lost (a reply sent before the new
            # client's response reader matched, on a loaded host)
            for _ in range(3):
                future = get_state.call_async(GetState.Request())
                deadline = time.monotonic() + 2.0
                while not future.done() and time.monotonic() < deadline:
                    time.sleep(0.01)
                if future.done():
                    return future.result().current_state.label
            raise AssertionError("hub_driver/get_state never answered")

        # one client for the whole test: a new one per call waits for its own discovery
        change_state = listener.node.create_client(ChangeState, "hub_driver/change_state")
        assert change_state.wait_for_service(timeout_sec=DEADLINE_S)

        def change(transition_id):
            future = change_state.call_async(ChangeState.Request(
                transition=Transition(id=transition_id)))
            deadline = time.monotonic() + DEADLINE_S
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.01)
            assert future.done(), "hub_driver/change_state did not answer"
            return future.result().success

        def publishers():
            return listener.node.count_publishers(contract.TOPIC_JOINT_STATES.name)

        assert driver.state == rcl_state() == "unconfigured" and publishers() == 0
        while not change(Transition.TRANSITION_CONFIGURE):  # a loaded host may time it out
            assert driver.state == rcl_state() == "unconfigured"
        assert driver.state == rcl_state() == "inactive"
        wait_until(lambda: publishers() == 1, "the joint_states publisher to appear")
        clock.advance(0.5)
        assert not listener.messages[contract.TOPIC_JOINT_STATES.name]  # inactive: silent
        while not change(Transition.TRANSITION_ACTIVATE):
            assert driver.state == rcl_state() == "inactive"
        assert driver.state == rcl_state() == "active"
        assert listener.wait_for(lambda m: m[contract.TOPIC_JOINT_STATES.name], DEADLINE_S)
        assert change(Transition.TRANSITION_DEACTIVATE)
        assert driver.state == rcl_state() == "inactive"
        assert change(Transition.TRANSITION_CLEANUP)
        assert driver.state == rcl_state() == "unconfigured"
        wait_until(lambda: publishers() == 0, "the joint_states publisher to go")
    finally:
        driver.close()


def test_thread_priority_puts_the_control_loop_alone_at_sched_fifo(sim_servo, clock, listener):
    """ros2_control's thread_priority, here: the control loop's thread runs at SCHED_FIFO as the
    kernel reports it for that thread, the node's other threads at the default, and
    /diagnostics says what the loop got."""
    driver = active_driver(sim_servo.pty.path, clock, thread_priority=10)
    try:
        controller = driver.node.supervisor.controller
        wait_until(lambda: controller.scheduling is not None, "the loop to start")
        assert os.sched_getscheduler(controller._thread.native_id) == os.SCHED_FIFO
        assert os.sched_getparam(controller._thread.native_id).sched_priority == 10
        assert os.sched_getscheduler(driver.thread.native_id) == os.SCHED_OTHER  # the spin

        def said(messages):
            return any(kv.key == "scheduling" and kv.value == "SCHED_FIFO priority 10"
                       for d in messages["/diagnostics"] for s in d.status
                       if s.name.startswith("hub_driver") for kv in s.values)
        assert listener.wait_for(said, DEADLINE_S)
    finally:
        driver.close()


@pytest.mark.parametrize("node_class", ["hub_driver", "daq"])
def test_a_destroyed_device_node_leaves_the_graph_without_the_garbage_collector(node_class):
    """The flake this caught: a hub_driver closed by one test stayed in the graph, half torn
    down, until Python's garbage collector took rclpy's lifecycle state machine (it holds the
    node's handle); the next test's client then saw one get_state request reader and two
    reply writers, and rmw_fastrtps never called the service available. With the collector
    held off, a destroyed device node (hub_driver, daq: flm_common.device_node) leaves an
    observer's graph (rcl's, another context) and takes its lifecycle services with it."""
    import gc

    from flm_sensors.daq_node import DaqNode

    cls = {"hub_driver": HubDriverNode, "daq": DaqNode}[node_class]
    observer = Listener([], name="graph_observer")
    gc.disable()
    try:
        node = InProcessNode(cls, autostart=False)

        def present():
            return any(name == node_class
                       for name, _ in observer.node.get_node_names_and_namespaces())
        wait_until(present, f"{node_class} to appear")
        node.close()
        wait_until(lambda: not present(), f"{node_class} to leave the graph")
        wait_until(lambda: not observer.node.get_publishers_info_by_topic(
            f"rr/{node_class}/get_stateReply", no_mangle=True),
            f"{node_class}'s get_state to go")
    finally:
        gc.enable()
        observer.close()


def test_hub_result_carries_each_requests_outcome_as_its_service_answered(sim_servo, clock):
    """hub/result (the contract's): for each request, one status named for it, OK when
    accepted and WARN when refused, its message the service's answer word for word, stamped,
    from the node; latched, so a listener that joins afterwards still gets it."""
    driver = active_driver(sim_servo.pty.path, clock)
    try:
        caller = Listener([], name="hub_result_caller")
        try:
            refused = caller.call(Trigger, "hub/move", Trigger.Request())  # disarmed
            armed = caller.call(SetBool, "hub/enable", SetBool.Request(data=True))
        finally:
            caller.close()
        late = Listener([(contract.TOPIC_HUB_RESULT, DiagnosticArray)], name="hub_result_late")
        try:
            assert late.wait_for(lambda m: len(m["hub/result"]) >= 2, DEADLINE_S)
            statuses = [(s.name, s.level, s.message, s.hardware_id)
                        for m in late.messages["hub/result"] for s in m.status]
            stamps = [m.header.stamp.sec for m in late.messages["hub/result"]]
        finally:
            late.close()
    finally:
        driver.close()
    assert not refused.success and armed.success
    assert statuses[-2:] == [
        ("hub/move", DiagnosticStatus.WARN, refused.message, "hub_driver"),
        ("hub/enable true", DiagnosticStatus.OK, armed.message, "hub_driver")]
    assert all(s > 0 for s in stamps)


#: the fresh clients of the load test, and the CPU-bound processes beside them
FRESH_CLIENTS = 8
LOAD_PROCESSES = 2


@pytest.mark.slow
@pytest.mark.fault_drill
def test_under_load_every_request_of_a_new_client_gets_its_answer_or_its_outcome(servo,
                                                                                 ros_env):
    """No request to the hub's services goes unanswered: hub_driver in its own process at the
    default scheduler, beside CPU-bound processes (two a core with the suite's workers); each
    request from a new client (its own DDS participant, as each `ros2 service call` and `flm
    move` is) gets its answer, or, where rmw_fastrtps drops it because the server had not yet
    matched the new client ("client will not receive response", ros2/rmw_fastrtps#842), its
    outcome on hub/result (latched, named for the request, stamped after it was sent), which
    `flm move` reads after its --timeout. The outside reference: rmw_fastrtps's own
    service, called as rclpy's client calls it."""
    busy = [subprocess.Popen([sys.executable, "-c", "while True:\n    pass\n"])
            for _ in range(LOAD_PROCESSES)]
    proc = subprocess.Popen([shutil.which("hub_driver"), "--ros-args", "-p",
                             f"port:={servo.pty.path}"], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        outcomes = [fresh_request(k) for k in range(FRESH_CLIENTS)]
    finally:
        for process in busy:
            process.kill()
            process.wait()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    assert all(answered or result for answered, result in outcomes), (outcomes, err[-3000:])
    # every outcome is on hub/result, answered or not
    assert all(result for _, result in outcomes), outcomes
    assert proc.returncode == 0, err


def fresh_request(k: int) -> tuple[bool, bool]:
    """hub/enable (true, false, true, ...: each unlike the last) from a client of its own: was
    it answered, and is its outcome on hub/result."""
    client = Listener([(contract.TOPIC_HUB_RESULT, DiagnosticArray)], name=f"fresh_{k}")
    try:
        name = f"hub/enable {'true' if k % 2 == 0 else 'false'}"
        service = client.node.create_client(SetBool, contract.SERVICE_HUB_ENABLE.name)
        assert service.wait_for_service(timeout_sec=60.0), "no hub/enable in 60 s"
        sent = time.time_ns()
        future = service.call_async(SetBool.Request(data=k % 2 == 0))

        def outcome() -> bool:
            with client.lock:
                return any(s.name == name for m in client.messages["hub/result"]
                           for s in m.status
                           if m.header.stamp.sec * 10**9 + m.header.stamp.nanosec >= sent - 10**8)

        deadline = time.monotonic() + DEADLINE_S
        while not (future.done() and outcome()) and time.monotonic() < deadline:
            time.sleep(0.01)
        return future.done(), outcome()
    finally:
        client.close()
