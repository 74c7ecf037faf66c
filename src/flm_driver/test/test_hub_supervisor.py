"""hub_driver's policy without DDS (flm_driver.hub_supervisor), through the real dynamixel-sdk
against an emulated servo on a pseudo-terminal and on a simulated clock: the limits checked
against the servo's own, the reconnect's schedule, the reboot that clears a latched fault, and
what /diagnostics would say."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from typing import Any

import pytest

from flm_common.clock import SimulatedClock
from flm_common.health import ERROR, OK, WARN
from flm_common.move_validation import MoveLimits, MoveRejected
from flm_driver.errors import SupervisorError
from flm_driver.hub_parameters import HUB_DRIVER, HubDriverSettings, hub_driver_settings
from flm_driver.hub_supervisor import RECONNECT_PERIOD_S, HubSupervisor, check_limits
from flm_driver.servo_emulator import EmulatedServo, ServoPty

SERVO_TEXT = "servo limits"


@pytest.mark.parametrize(("min_deg", "max_deg", "zero_deg", "velocity", "fails"), [
    (-90, 90, 0, 2.0, None),
    (-90, 90, 100, 2.0, "position limits"),  # zero shifts the span past +180 deg
    (-200, 90, 0, 2.0, "position limits"),
    (-90, 90, 0, 3.0, "Velocity Limit"),
])
def test_the_limits_must_lie_inside_the_servos(min_deg, max_deg, zero_deg, velocity, fails):
    limits = MoveLimits(math.radians(min_deg), math.radians(max_deg), velocity, 10.0)

    def check() -> None:
        check_limits(limits, math.radians(zero_deg), -math.pi, math.pi, 2.618, SERVO_TEXT)

    if fails is None:
        check()
    else:
        with pytest.raises(ValueError, match=fails):
            check()


def settings(port: str, **overrides: Any) -> HubDriverSettings:
    raw = {p.name: p.default for p in HUB_DRIVER}
    raw.update(port=port, **overrides)
    return hub_driver_settings(raw)


class Supervised:
    def __init__(self, **overrides: Any) -> None:
        self.clock = SimulatedClock()
        self.servo = EmulatedServo(clock=self.clock.monotonic)
        self.pty = ServoPty([self.servo])
        self.events: list[tuple[str, str]] = []
        self.supervisor = HubSupervisor(settings(self.pty.path, **overrides), self.clock,
                                        lambda sample: None,
                                        lambda level, text: self.events.append((level, text)))

    def close(self) -> None:
        self.supervisor.release()
        self.pty.close()


@pytest.fixture
def supervised() -> Iterator[Supervised]:
    rig = Supervised()
    yield rig
    rig.close()


def test_configure_activate_and_status_on_the_emulated_servo(supervised: Supervised) -> None:
    sup = supervised.supervisor
    assert "H54-100-S500-R" in sup.configure() and "servo limits" in sup.servo_limits_text
    assert sup.status("inactive").level == WARN
    assert "disarmed" in sup.activate()
    status = sup.status("active")
    assert status.level == OK and status.values["torque_enabled"] is False
    with pytest.raises(MoveRejected, match="not active"):
        sup.enable("inactive", True)
    assert sup.enable("active", True) == "torque on, armed" and supervised.servo.torque_on
    sup.release()
    assert not supervised.servo.torque_on  # torque_off_on_exit


def test_a_latched_fault_refuses_arming_until_the_reboot(supervised: Supervised) -> None:
    sup = supervised.supervisor
    sup.configure()
    sup.activate()
    sup.enable("active", True)
    with supervised.pty.locked():
        supervised.servo.raise_hardware_error(0x04)
    deadline = time.monotonic() + 30
    while sup.status("active").level != ERROR:
        assert time.monotonic() < deadline, "the fault was never latched"
        time.sleep(0.005)
    assert "overheating" in sup.status("active").message
    with pytest.raises(MoveRejected, match="call hub/reboot"):
        sup.enable("active", True)
    assert "rebooted" in sup.reboot()
    assert sup.status("active").level == OK
    assert sup.enable("active", True) == "torque on, armed"


def test_no_servo_fails_configure_and_the_retry_follows_the_clock() -> None:
    clock = SimulatedClock()
    sup = HubSupervisor(settings("/dev/flm-no-such-port"), clock, lambda sample: None,
                        lambda level, text: None)
    with pytest.raises(SupervisorError, match="configure"):
        sup.configure()
    assert sup.status("unconfigured").level == ERROR
    sup.lost = True
    assert sup.retry_due("unconfigured")  # at once after the loss
    assert not sup.retry_due("unconfigured")
    clock.advance(RECONNECT_PERIOD_S / 2)
    assert not sup.retry_due("unconfigured")
    clock.advance(RECONNECT_PERIOD_S)
    assert sup.retry_due("unconfigured")
    assert not sup.retry_due("active")  # only while unconfigured
    with pytest.raises(SupervisorError, match="reconnecting every"):
        sup.configure()


def test_without_autostart_nothing_is_retried() -> None:
    sup = HubSupervisor(settings("/dev/flm-no-such-port", autostart=False), SimulatedClock(),
                        lambda sample: None, lambda level, text: None)
    sup.lost = True
    assert not sup.retry_due("unconfigured")
