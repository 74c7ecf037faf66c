"""Control-table descriptions: items, units, models, the stream layout."""

from __future__ import annotations

import math

import pytest

from flm_driver.control_table import (
    LEGACY_PRO_H54,
    PRO_PLUS_H54,
    Item,
    hardware_error_text,
    stream_layout,
    table_for_model_number,
)


@pytest.mark.parametrize(("item", "value"), [(Item(0, 4, True), -250961), (Item(0, 4, True), 5),
                                             (Item(0, 2, True), -1), (Item(0, 2), 65535),
                                             (Item(0, 1), 255)])
def test_items_round_trip(item: Item, value: int) -> None:
    assert item.decode(item.encode(value)) == value


@pytest.mark.parametrize(("number", "table"), [(53768, LEGACY_PRO_H54), (2010, PRO_PLUS_H54),
                                               (53769, PRO_PLUS_H54)])
def test_model_numbers_select_their_layout(number: int, table: object) -> None:
    assert table_for_model_number(number) is table


def test_an_unknown_model_is_named_in_the_error() -> None:
    with pytest.raises(ValueError, match=r"12345.*53768"):
        table_for_model_number(12345)


def test_units_from_the_e_manual() -> None:
    # 45 deg is about 62,740 pulses on the legacy PRO; 0.00199234 rpm = 2.0864e-4 rad/s
    assert round(math.radians(45) / LEGACY_PRO_H54.rad_per_pulse) == 62740
    assert LEGACY_PRO_H54.rad_s_per_velocity_unit == pytest.approx(2.0864e-4, rel=1e-4)
    assert LEGACY_PRO_H54.position_range_pulses == 250961
    assert LEGACY_PRO_H54.external_port_data(1).address == 626
    assert LEGACY_PRO_H54.external_port_mode(4).address == 47
    assert PRO_PLUS_H54.external_port_data(2).address == 602


@pytest.mark.parametrize("table", [LEGACY_PRO_H54, PRO_PLUS_H54])
@pytest.mark.parametrize("port", [1, 2, 3, 4])
def test_one_cycle_is_one_write_block_and_one_read_block(table: object, port: int) -> None:
    layout = stream_layout(table, port)
    targets = layout.indirect_targets()
    goal = table["goal_position"].address
    trigger = table.external_port_data(port).address
    assert targets[:6] == [goal, goal + 1, goal + 2, goal + 3, trigger, trigger + 1]
    assert layout.write_size == 6 and layout.read_size == 11
    assert layout.read_address == layout.write_address + 6
    assert layout.decode_read(b"".join(
        layout.item(n).encode(v) for n, v in zip(layout.read_items, (-5, -7, -3, 0x21),
                                                 strict=True))) == {
        "present_position": -5, "present_velocity": -7, "present_current": -3,
        "hardware_error_status": 0x21}


def test_port_numbers_outside_1_to_4_are_refused() -> None:
    with pytest.raises(ValueError, match="1-4"):
        LEGACY_PRO_H54.external_port_data(5)


def test_hardware_error_bits_are_named() -> None:
    assert hardware_error_text(0x24) == "overheating, overload"
    assert hardware_error_text(0) == "none"
