"""The emulated servo's control-table semantics, packet by packet."""

from __future__ import annotations

import pytest

from flm_driver.control_table import LEGACY_PRO_H54, PRO_PLUS_H54, ControlTable
from flm_driver.protocol2 import Instruction, PacketReader, StatusError, instruction_packet
from flm_driver.servo_emulator import EmulatedServo


def ask(servo: EmulatedServo, instruction: int, params: bytes = b""):
    reply = servo.handle(next(PacketReader().feed(instruction_packet(1, instruction, params))))
    return next(PacketReader().feed(reply)) if reply else None


def write(servo: EmulatedServo, address: int, data: bytes):
    return ask(servo, Instruction.WRITE, address.to_bytes(2, "little") + data)


def read(servo: EmulatedServo, address: int, length: int):
    return ask(servo, Instruction.READ, address.to_bytes(2, "little")
               + length.to_bytes(2, "little"))


@pytest.mark.parametrize("table", [LEGACY_PRO_H54, PRO_PLUS_H54])
def test_ping_reports_the_model_number(table: ControlTable) -> None:
    status = ask(EmulatedServo(table), Instruction.PING)
    assert int.from_bytes(status.params[:2], "little") == table.model_numbers[0]


def test_eeprom_is_locked_while_torque_is_on() -> None:
    servo = EmulatedServo()
    mode = LEGACY_PRO_H54["operating_mode"].address
    assert write(servo, mode, b"\x03").error == 0
    write(servo, LEGACY_PRO_H54["torque_enable"].address, b"\x01")
    assert write(servo, mode, b"\x01").error == StatusError.ACCESS
    assert servo.get("operating_mode") == 3


def test_indirect_data_reads_and_writes_the_addresses_it_points_at() -> None:
    servo = EmulatedServo()
    goal = LEGACY_PRO_H54["goal_position"].address
    base = LEGACY_PRO_H54["indirect_address_1"].address
    write(servo, base, b"".join((goal + i).to_bytes(2, "little") for i in range(4)))
    write(servo, LEGACY_PRO_H54["torque_enable"].address, b"\x01")
    data = LEGACY_PRO_H54["indirect_data_1"].address
    write(servo, data, (-1234).to_bytes(4, "little", signed=True))
    assert servo.get("goal_position") == -1234
    assert servo.log.goals[-1][1] == -1234
    assert read(servo, data, 4).params == (-1234).to_bytes(4, "little", signed=True)


def test_a_hardware_error_sets_alert_turns_torque_off_and_reboot_clears_it() -> None:
    servo = EmulatedServo()
    write(servo, LEGACY_PRO_H54["torque_enable"].address, b"\x01")
    servo.raise_hardware_error(0x20)
    status = ask(servo, Instruction.PING)
    assert status.error & StatusError.ALERT
    assert not servo.torque_on
    assert write(servo, LEGACY_PRO_H54["torque_enable"].address, b"\x01").error == \
        StatusError.ACCESS | StatusError.ALERT
    ask(servo, Instruction.REBOOT)
    assert not ask(servo, Instruction.PING).error & StatusError.ALERT
    assert read(servo, LEGACY_PRO_H54["hardware_error_status"].address, 1).params == b"\x00"


def test_read_only_items_refuse_writes_and_unknown_instructions_are_errors() -> None:
    servo = EmulatedServo()
    assert write(servo, LEGACY_PRO_H54["present_position"].address, bytes(4)).error == \
        StatusError.ACCESS
    assert ask(servo, 0x77).error == StatusError.INSTRUCTION
    assert read(servo, 1020, 10).error == StatusError.DATA_RANGE


def test_port_levels_are_logged_only_for_digital_outputs() -> None:
    servo = EmulatedServo()
    port = LEGACY_PRO_H54.external_port_data(2).address
    write(servo, port, b"\x01\x00")
    assert servo.log.ports == []  # still an analog input
    write(servo, LEGACY_PRO_H54.external_port_mode(2).address, b"\x01")
    write(servo, port, b"\x00\x00")
    write(servo, port, b"\x01\x00")
    assert [(p, level) for _, p, level in servo.log.ports] == [(2, 0), (2, 1)]
