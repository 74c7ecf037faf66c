"""An emulated DYNAMIXEL PRO servo on a pseudo-terminal, speaking Protocol 2.0 to the real SDK.

Used by the driver's tests and by ``flm emulate``. The servo keeps a byte image of its control
table (flm_driver.control_table) with the semantics the driver relies on: the EEPROM area is
locked while torque is on, Indirect Data reads and writes go to the addresses the Indirect
Address entries point at, the Alert bit is set in every status while a hardware error is latched
(which also turns torque off), and Reboot clears it. Every goal position and every level change
of an external port set as a digital output is logged with its monotonic time. Faults to inject:
dropped replies, replies with a bad CRC, a hardware error, and a closed port (an unplugged
adapter: the client then gets EIO).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from flm_common.pty_port import RawPty
from flm_common.realtime import ask_for_fifo, emulator_priority
from flm_driver.control_table import LEGACY_PRO_H54, PORT_DIGITAL_OUT, ControlTable
from flm_driver.protocol2 import (
    BROADCAST_ID,
    Instruction,
    Packet,
    PacketReader,
    StatusError,
    status_packet,
)

__all__ = ["FIRMWARE_VERSION", "MEMORY_SIZE", "EmulatedServo", "Faults", "Log", "Motion",
           "ServoPty"]

MEMORY_SIZE = 1024
FIRMWARE_VERSION = 38


@dataclass
class Motion:
    """The servo's response to its goal. Default: an ideal servo that is where it was told to be,
    with the velocity of its goals. ``flm emulate`` replaces it with the twin's hub."""

    position: int = 0
    velocity: float = 0.0  # pulses per second
    current: float = 0.0  # A
    _last: tuple[float, int] | None = None

    #: time constant of the velocity estimate [s]: goals arrive with the host's jitter
    VELOCITY_TAU_S = 0.02

    def on_goal(self, now: float, goal: int) -> None:
        """The emulated hub follows a new goal."""
        if self._last is not None and now > self._last[0]:
            dt = now - self._last[0]
            raw = (goal - self._last[1]) / dt
            self.velocity += min(1.0, dt / self.VELOCITY_TAU_S) * (raw - self.velocity)
        self._last = (now, goal)
        self.position = goal

    def state(self, now: float) -> tuple[int, float, float]:
        """Position [pulses], velocity and current at ``now``."""
        if self._last is not None and now - self._last[0] > 0.05:
            self.velocity = 0.0
        return self.position, self.velocity, self.current


@dataclass
class Faults:
    """Faults to inject, read by the emulator thread at each packet."""

    drop_replies: int = 0  # the next n replies are not sent
    drop_sync_reads: int = 0  # the next n replies to a Sync Read are not sent
    drop_every: int = 0  # every n-th reply is not sent (0: never)
    bad_crc_replies: int = 0  # the next n replies have a wrong CRC
    stall_s: float = 0.0  # delay before each reply


@dataclass
class Log:
    """What the emulated servo received: goals, port levels and torque changes, stamped."""

    goals: list[tuple[float, int]] = field(default_factory=list)  # (monotonic time, pulses)
    ports: list[tuple[float, int, int]] = field(default_factory=list)  # (time, port, level)
    torque: list[tuple[float, int]] = field(default_factory=list)
    packets: int = 0
    replies_dropped: int = 0
    reboots: int = 0

    def trim(self, limit: int) -> None:
        """Keep the newest ``limit`` entries of each list (a long-running emulator)."""
        for entries in (self.goals, self.ports, self.torque):
            if len(entries) > limit:
                del entries[:len(entries) - limit]


class EmulatedServo:
    """An H54 emulated: its control table's memory and semantics (EEPROM locked under torque,
    indirect addresses, hardware errors, reboot) and its motion."""

    def __init__(self, table: ControlTable = LEGACY_PRO_H54, servo_id: int = 1,
                 model_number: int | None = None, motion: Motion | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 log_limit: int | None = None) -> None:
        self.table = table
        self.log_limit = log_limit
        self.id = servo_id
        self.memory = bytearray(MEMORY_SIZE)
        self.motion = motion or Motion()
        self.clock = clock
        self.log = Log()
        self.faults = Faults()
        self.hardware_error = 0
        self._put("model_number", model_number or table.model_numbers[0])
        self._put("id", servo_id)
        self._put("baud_rate", 3)
        self._put("return_delay_time", 250)
        self._put("operating_mode", 3)
        half = table.position_range_pulses
        self._put("max_position_limit", half)
        self._put("min_position_limit", -half)
        # about 2.6 rad/s (the H54's no-load 33.3 rpm is 3.5 rad/s)
        self._put("velocity_limit", round(25.0 / table.velocity_unit_rpm))
        self._put("acceleration_limit", 0)
        self._put("present_input_voltage", 240)
        self._put("present_temperature", 36)
        self._put("status_return_level", 2)

    # -- memory ------------------------------------------------------------------------------
    def _put(self, name: str, value: int) -> None:
        item = self.table[name]
        self.memory[item.address:item.address + item.size] = item.encode(value)

    def get(self, name: str) -> int:
        """The control-table item ``name``'s value."""
        item = self.table[name]
        return item.decode(bytes(self.memory[item.address:item.address + item.size]))

    @property
    def torque_on(self) -> bool:
        """Whether Torque Enable is set."""
        return bool(self.memory[self.table["torque_enable"].address])

    def port_level(self, port: int) -> int:
        """The level of external port ``port``."""
        item = self.table.external_port_data(port)
        return item.decode(bytes(self.memory[item.address:item.address + item.size]))

    def _indirect_data_range(self) -> range:
        start = self.table["indirect_data_1"].address
        return range(start, start + self.table.indirect_count)

    def _resolve(self, address: int) -> int:
        data = self._indirect_data_range()
        if address in data:
            entry = self.table["indirect_address_1"].address + 2 * (address - data.start)
            return int.from_bytes(self.memory[entry:entry + 2], "little")
        return address

    def _refresh(self) -> None:
        position, velocity, current = self.motion.state(self.clock())
        self._put("present_position", position)
        self._put("present_velocity", round(velocity * 60.0 / self.table.pulses_per_rev
                                            / self.table.velocity_unit_rpm))
        self._put("present_current", round(current / self.table.current_unit_a))
        self._put("hardware_error_status", self.hardware_error)
        self._put("moving", int(abs(velocity) > 0.0))

    def read(self, address: int, length: int) -> bytes:
        """``length`` bytes of the control table from ``address`` (indirect data resolved)."""
        if address < 0 or length < 0 or address + length > MEMORY_SIZE:
            raise _StatusFault(StatusError.DATA_RANGE)
        self._refresh()
        return bytes(self.memory[self._resolve(a)] for a in range(address, address + length))

    def write(self, address: int, data: bytes) -> None:
        """Write ``data`` at ``address`` as the servo does (refused where it refuses)."""
        if address < 0 or address + len(data) > MEMORY_SIZE:
            raise _StatusFault(StatusError.DATA_RANGE)
        targets = [self._resolve(a) for a in range(address, address + len(data))]
        if self.torque_on and any(t < self.table.eeprom_end for t in targets):
            raise _StatusFault(StatusError.ACCESS)  # EEPROM is locked while torque is on
        read_only = ("model_number", "present_position", "present_velocity", "present_current",
                     "present_input_voltage", "present_temperature", "hardware_error_status",
                     "moving")
        for name in read_only:
            item = self.table[name]
            if any(item.address <= t < item.address + item.size for t in targets):
                raise _StatusFault(StatusError.ACCESS)
        torque = self.table["torque_enable"].address
        if self.hardware_error and torque in targets and data[targets.index(torque)]:
            raise _StatusFault(StatusError.ACCESS)  # a latched error keeps torque off
        before_ports = [self.port_level(p) for p in (1, 2, 3, 4)]
        before_torque = self.torque_on
        for t, byte in zip(targets, data, strict=True):
            self.memory[t] = byte
        now = self.clock()
        goal = self.table["goal_position"]
        if any(goal.address <= t < goal.address + goal.size for t in targets):
            value = self.get("goal_position")
            low, high = self.get("min_position_limit"), self.get("max_position_limit")
            if self.torque_on:
                value = max(low, min(high, value))
                self.motion.on_goal(now, value)
            self.log.goals.append((now, value))
        for port in (1, 2, 3, 4):
            mode = self.memory[self.table.external_port_mode(port).address]
            level = self.port_level(port)
            if mode == PORT_DIGITAL_OUT and level != before_ports[port - 1]:
                self.log.ports.append((now, port, level))
        if self.torque_on != before_torque:
            self.log.torque.append((now, int(self.torque_on)))
        if self.log_limit is not None and len(self.log.goals) > 2 * self.log_limit:
            self.log.trim(self.log_limit)

    def raise_hardware_error(self, bits: int, shutdown: bool = True) -> None:
        """Latch a hardware error: every status carries Alert; ``shutdown`` (the error is in
        the Shutdown mask, the default's overheating, overload, ...): torque goes off. Outside
        the mask (input voltage, by default) the servo keeps its torque on."""
        self.hardware_error = bits
        if shutdown:
            self.memory[self.table["torque_enable"].address] = 0
            self.log.torque.append((self.clock(), 0))

    def reboot(self) -> None:
        """Reboot: the hardware error cleared, torque off."""
        self.hardware_error = 0
        self.log.reboots += 1
        self.memory[self.table["torque_enable"].address] = 0
        for port in (1, 2, 3, 4):
            item = self.table.external_port_data(port)
            if self.port_level(port):
                self.log.ports.append((self.clock(), port, 0))
            self.memory[item.address:item.address + item.size] = bytes(item.size)

    # -- packets -----------------------------------------------------------------------------
    def _status(self, error: int = 0, params: bytes = b"") -> bytes:
        if self.hardware_error:
            error |= StatusError.ALERT
        return status_packet(self.id, error, params)

    def handle(self, packet: Packet) -> bytes | None:
        """The reply to one instruction packet, or None."""
        if packet.instruction == 0x55:
            return None
        p = packet.params
        mine = packet.servo_id in (self.id, BROADCAST_ID)
        try:
            if packet.instruction == Instruction.SYNC_WRITE and packet.servo_id == BROADCAST_ID:
                address, length = int.from_bytes(p[0:2], "little"), int.from_bytes(p[2:4], "little")
                for i in range(4, len(p), length + 1):
                    if p[i] == self.id:
                        self.write(address, p[i + 1:i + 1 + length])
                return None
            if packet.instruction == Instruction.SYNC_READ and packet.servo_id == BROADCAST_ID:
                address, length = int.from_bytes(p[0:2], "little"), int.from_bytes(p[2:4], "little")
                if self.id not in p[4:]:
                    return None
                return self._status(0, self.read(address, length))
            if not mine:
                return None
            if packet.instruction == Instruction.PING:
                model = self.get("model_number")
                return self._status(0, model.to_bytes(2, "little") + bytes([FIRMWARE_VERSION]))
            if packet.instruction == Instruction.READ:
                address, length = int.from_bytes(p[0:2], "little"), int.from_bytes(p[2:4], "little")
                return self._status(0, self.read(address, length))
            if packet.instruction == Instruction.WRITE:
                self.write(int.from_bytes(p[0:2], "little"), p[2:])
                return self._status() if packet.servo_id != BROADCAST_ID else None
            if packet.instruction == Instruction.REBOOT:
                self.reboot()
                return status_packet(self.id, 0)
            raise _StatusFault(StatusError.INSTRUCTION)
        except _StatusFault as fault:
            if packet.servo_id == BROADCAST_ID and packet.instruction == Instruction.SYNC_WRITE:
                return None
            return self._status(fault.code)


class _StatusFault(Exception):
    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


class ServoPty:
    """A pseudo-terminal with emulated servos behind it; hand ``path`` to the driver."""

    def __init__(self, servos: list[EmulatedServo], thread_priority: int | None = None) -> None:
        """``thread_priority``: the SCHED_FIFO priority its thread asks for (None:
        FLM_EMULATOR_PRIORITY's, flm_common.realtime; 0: none): the emulated servo of a load
        test is the hardware, which the PC's load does not starve."""
        self.thread_priority = emulator_priority() if thread_priority is None \
            else thread_priority
        self.servos = servos
        self._pty = RawPty()
        self.path = self._pty.path
        self.reader = PacketReader()
        self._lock = threading.Lock()
        self._running = True
        self.unplugged = False
        self._thread = threading.Thread(target=self._serve, name="servo-emulator", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        ask_for_fifo(self.thread_priority)
        while self._running:
            try:
                data = self._pty.read(0.05)
            except OSError:
                return
            if not data:
                continue
            for packet in self.reader.feed(data):
                for servo in self.servos:
                    with self._lock:
                        servo.log.packets += 1
                        reply = servo.handle(packet)
                        if reply is None:
                            continue
                        reply = self._apply_faults(servo, reply, packet)
                    if reply is not None:
                        try:
                            self._pty.write(reply)
                        except OSError:
                            return

    @staticmethod
    def _apply_faults(servo: EmulatedServo, reply: bytes, packet: Packet) -> bytes | None:
        f = servo.faults
        count = servo.log.packets
        if f.drop_sync_reads > 0 and packet.instruction == Instruction.SYNC_READ:
            f.drop_sync_reads -= 1
            servo.log.replies_dropped += 1
            return None
        if f.drop_replies > 0:
            f.drop_replies -= 1
            servo.log.replies_dropped += 1
            return None
        if f.drop_every and count % f.drop_every == 0:
            servo.log.replies_dropped += 1
            return None
        if f.bad_crc_replies > 0:
            f.bad_crc_replies -= 1
            reply = reply[:-2] + bytes([reply[-2] ^ 0xFF, reply[-1]])
        if f.stall_s > 0:
            time.sleep(f.stall_s)
        return reply

    def locked(self) -> threading.Lock:
        """Hold it to change a servo's state between packets."""
        return self._lock

    def unplug(self) -> None:
        """Close both ends, as when the USB adapter is pulled: the driver's next read or write
        fails with EIO."""
        self.unplugged = True
        self.close()

    def close(self) -> None:
        """Stop serving and close the pseudo-terminal."""
        self._running = False
        self._pty.close()
        self._thread.join(timeout=1.0)

    def __enter__(self) -> ServoPty:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
