"""The servo's control tables, one description per firmware layout, and their units.

Everything the driver and the emulator know about a model's memory map is here, so that no
address is written twice. Sources (docs/sources.md, section 2): e-manual
``docs/en/dxl/pro/h54-100-s500-r.md`` with ``control_table_*_pro.md`` (legacy PRO, model 53768)
and ``docs/en/dxl/p/ph54-100-s500-r.md`` (PRO+ layout: PH54-100-S500-R 2010, and the H54
"R(A)" firmware 53769). Pure data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["HARDWARE_ERRORS", "LEGACY_PRO_H54", "MODELS", "PORT_DIGITAL_OUT", "POSITION_MODE",
           "PRO_PLUS_H54", "TABLES", "TORQUE_PER_AMP", "ControlTable", "Item", "StreamLayout",
           "hardware_error_text", "stream_layout", "table_for_model_number"]


@dataclass(frozen=True)
class Item:
    """One control-table item: address, size in bytes, whether signed."""

    address: int
    size: int
    signed: bool = False

    def decode(self, data: bytes) -> int:
        """The item's value from its little-endian bytes."""
        return int.from_bytes(data[:self.size], "little", signed=self.signed)

    def encode(self, value: int) -> bytes:
        """The item's little-endian bytes of ``value`` (ValueError out of range)."""
        if self.signed:
            value = max(-(1 << (8 * self.size - 1)), min(value, (1 << (8 * self.size - 1)) - 1))
        return int(value).to_bytes(self.size, "little", signed=self.signed)


#: Operating Mode values
POSITION_MODE = 3
#: External Port Mode values
PORT_DIGITAL_OUT = 1
#: Hardware Error Status / Shutdown bits
HARDWARE_ERRORS = {0: "input voltage", 1: "motor hall sensor", 2: "overheating",
                   3: "motor encoder", 4: "electrical shock", 5: "overload"}


def hardware_error_text(bits: int) -> str:
    """The names of the Hardware Error Status bits set in ``bits`` (sources.md section 2)."""
    names = [name for bit, name in HARDWARE_ERRORS.items() if bits & (1 << bit)]
    return ", ".join(names) if names else "none"


@dataclass(frozen=True)
class ControlTable:
    """One control-table layout (legacy PRO or PRO+): its items, model numbers and units."""

    name: str
    model_numbers: tuple[int, ...]
    pulses_per_rev: int
    velocity_unit_rpm: float
    current_unit_a: float
    #: addresses below this are EEPROM: writable only with torque off
    eeprom_end: int
    #: first External Port Mode / Data item; ports 1-4 follow at +1 / +2
    external_port_mode_1: int
    external_port_data_1: int
    items: dict[str, Item] = field(default_factory=dict)
    #: number of Indirect Address entries (each 2 bytes from indirect_address_1)
    indirect_count: int = 0

    def __getitem__(self, name: str) -> Item:
        return self.items[name]

    def external_port_mode(self, port: int) -> Item:
        """The External Port Mode item of ``port`` (1-4)."""
        _check_port(port)
        return Item(self.external_port_mode_1 + port - 1, 1)

    def external_port_data(self, port: int) -> Item:
        """The External Port Data item of ``port`` (1-4)."""
        _check_port(port)
        return Item(self.external_port_data_1 + 2 * (port - 1), 2)

    @property
    def rad_per_pulse(self) -> float:
        """Radians per position pulse."""
        return 2.0 * math.pi / self.pulses_per_rev

    @property
    def position_range_pulses(self) -> int:
        """The Position Limit items' range: +- half a turn."""
        return self.pulses_per_rev // 2

    @property
    def rad_s_per_velocity_unit(self) -> float:
        """Rad/s per velocity unit."""
        return self.velocity_unit_rpm * 2.0 * math.pi / 60.0


def _check_port(port: int) -> None:
    if port not in (1, 2, 3, 4):
        raise ValueError(f"external port must be 1-4, got {port}")


_COMMON_EEPROM = {
    "model_number": Item(0, 2),
    "id": Item(7, 1),
    "baud_rate": Item(8, 1),
    "return_delay_time": Item(9, 1),
    "operating_mode": Item(11, 1),
}

LEGACY_PRO_H54 = ControlTable(
    name="H54-100-S500-R (legacy PRO)",
    model_numbers=(53768,),
    pulses_per_rev=501923,
    velocity_unit_rpm=0.00199234,
    current_unit_a=0.016113,
    eeprom_end=562,
    external_port_mode_1=44,
    external_port_data_1=626,
    indirect_count=256,
    items={**_COMMON_EEPROM,
           "homing_offset": Item(13, 4, signed=True),
           "acceleration_limit": Item(26, 4),
           "velocity_limit": Item(32, 4),
           "max_position_limit": Item(36, 4, signed=True),
           "min_position_limit": Item(40, 4, signed=True),
           "shutdown": Item(48, 1),
           "indirect_address_1": Item(49, 2),
           "torque_enable": Item(562, 1),
           "goal_position": Item(596, 4, signed=True),
           "goal_velocity": Item(600, 4, signed=True),
           "goal_acceleration": Item(606, 4, signed=True),
           "moving": Item(610, 1),
           "present_position": Item(611, 4, signed=True),
           "present_velocity": Item(615, 4, signed=True),
           "present_current": Item(621, 2, signed=True),
           "present_input_voltage": Item(623, 2),
           "present_temperature": Item(625, 1),
           "indirect_data_1": Item(634, 1),
           "status_return_level": Item(891, 1),
           "hardware_error_status": Item(892, 1)},
)

PRO_PLUS_H54 = ControlTable(
    name="PH54-100-S500-R / H54-100-S500-R(A) (PRO+ layout)",
    model_numbers=(2010, 53769),
    pulses_per_rev=1003846,
    velocity_unit_rpm=0.01,
    current_unit_a=0.001,
    eeprom_end=512,
    external_port_mode_1=56,
    external_port_data_1=600,
    indirect_count=128,
    items={**_COMMON_EEPROM,
           "homing_offset": Item(20, 4, signed=True),
           "acceleration_limit": Item(40, 4),
           "velocity_limit": Item(44, 4),
           "max_position_limit": Item(48, 4, signed=True),
           "min_position_limit": Item(52, 4, signed=True),
           "shutdown": Item(63, 1),
           "indirect_address_1": Item(168, 2),
           "torque_enable": Item(512, 1),
           "status_return_level": Item(516, 1),
           "hardware_error_status": Item(518, 1),
           "goal_current": Item(550, 2, signed=True),
           "goal_velocity": Item(552, 4, signed=True),
           "goal_position": Item(564, 4, signed=True),
           "moving": Item(570, 1),
           "present_current": Item(574, 2, signed=True),
           "present_velocity": Item(576, 4, signed=True),
           "present_position": Item(580, 4, signed=True),
           "present_input_voltage": Item(592, 2),
           "present_temperature": Item(594, 1),
           "indirect_data_1": Item(634, 1)},
)

TABLES = (LEGACY_PRO_H54, PRO_PLUS_H54)
MODELS = {"legacy_pro": LEGACY_PRO_H54, "pro_plus": PRO_PLUS_H54}

#: Output torque per ampere of motor current [N m / A]: the H54-100-S500-R's continuous torque
#: over its continuous current (25.3 N m / 5.5 A, e-manual specifications). An estimate: it
#: ignores friction (no-load current 1.13 A) and the gear's efficiency away from that point.
TORQUE_PER_AMP = 25.3 / 5.5


def table_for_model_number(number: int) -> ControlTable:
    """The layout of a Model Number (ValueError for an unknown one)."""
    for table in TABLES:
        if number in table.model_numbers:
            return table
    known = ", ".join(f"{n} ({t.name})" for t in TABLES for n in t.model_numbers)
    raise ValueError(f"unknown model number {number}; flm knows {known}")


@dataclass(frozen=True)
class StreamLayout:
    """What the driver maps into the Indirect Data area so that each cycle is one sync write
    (goal position + the trigger's port data) and one sync read (position, velocity, current,
    hardware error status)."""

    write_items: tuple[str, ...]
    read_items: tuple[str, ...]
    table: ControlTable
    trigger_port: int

    def item(self, name: str) -> Item:
        """The item ``name`` in the cycle's stream (``trigger``: the trigger port's data)."""
        if name == "trigger":
            return self.table.external_port_data(self.trigger_port)
        return self.table[name]

    def indirect_targets(self) -> list[int]:
        """The address each Indirect Address entry points at, in order: write block first."""
        targets: list[int] = []
        for name in self.write_items + self.read_items:
            item = self.item(name)
            targets += range(item.address, item.address + item.size)
        return targets

    @property
    def write_size(self) -> int:
        """Bytes of the cycle's sync write."""
        return sum(self.item(n).size for n in self.write_items)

    @property
    def read_size(self) -> int:
        """Bytes of the cycle's sync read."""
        return sum(self.item(n).size for n in self.read_items)

    @property
    def write_address(self) -> int:
        """Address of the sync write (Indirect Data 1)."""
        return self.table["indirect_data_1"].address

    @property
    def read_address(self) -> int:
        """Address of the sync read (after the write's items)."""
        return self.write_address + self.write_size

    def encode_write(self, values: dict[str, int]) -> bytes:
        """The sync write's bytes of ``values``."""
        return b"".join(self.item(n).encode(values[n]) for n in self.write_items)

    def decode_read(self, data: bytes) -> dict[str, int]:
        """The sync read's items from its bytes."""
        out, offset = {}, 0
        for name in self.read_items:
            item = self.item(name)
            out[name] = item.decode(data[offset:offset + item.size])
            offset += item.size
        return out


def stream_layout(table: ControlTable, trigger_port: int) -> StreamLayout:
    """The cycle's stream for a layout: goal and trigger written, position, velocity, current and
    hardware error read."""
    return StreamLayout(("goal_position", "trigger"),
                        ("present_position", "present_velocity", "present_current",
                         "hardware_error_status"), table, trigger_port)
