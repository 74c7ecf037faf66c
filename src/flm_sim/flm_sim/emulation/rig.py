"""``flm emulate``'s rig: the test emulators of the H54 and of the serial DAQ, both backed by one
twin simulation, so that the rig's own nodes (hub_driver, daq) run against devices that behave
like the rig. Pure (no rclpy).

- The servo (flm_driver.servo_emulator, legacy PRO control table, Protocol 2.0 on a
  pseudo-terminal) hands each goal position it accepts to the servo model: the goals are
  samples of the driver's curve on its control schedule, so they are placed on a grid locked
  to their arrivals, and the cubic through the last four gives the hub's angle, rate and
  acceleration from each (what a servo's position loop makes of a stream of goals). That reference
  drives the twin's hub (``hub.drive`` prescribed: the hub follows it exactly; ``servo``, the
  motor as a degree of freedom on a stiff PD loop, can be chosen with ``--set`` but passes
  the host's timing jitter on to the link). Present position, velocity and current are the
  twin's hub angle, rate and torque at the moment of the read.
- The DAQ (flm_sensors.daq_emulator, the `serial` frame protocol on a second pseudo-terminal)
  samples at its rate: the two lasers' 4-20 mA outputs (the twin's laser model: standoff,
  noise, 1.5 kHz update, output lag, REP-117 specials) as the ADC counts of the daq node's own
  scaling, and the trigger line as the servo's external port output was at that instant.

Simulated time is the DAQ's: t = 0 at the DAQ's first sample, one twin step per DAQ sample. A
thread of its own keeps the twin at the present (just after every ``PHYSICS_EVERY_STEPS``
sample instants; the kernels release the GIL), never ahead of it, so never ahead of a goal that
has not arrived yet. The devices' threads do no physics: the servo must answer within the
driver's timeouts, and the DAQ sends each sample when its instant comes, as the real device
does. Its lasers' values were measured an output lag earlier (``TwinEngine.laser_readings``),
so they are simulated already; only with the twin's thread held up, or the lag switched off,
does the DAQ's thread simulate the rest of a burst. (The daq node's clock mapping takes the
fastest deliveries for the device's latency: a burst's physics before each write would bias
every stamp by its duration.)
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from flm_common.arrays import FloatArray
from flm_driver.control_table import LEGACY_PRO_H54, TORQUE_PER_AMP
from flm_driver.hub_parameters import hub_driver_settings
from flm_driver.servo_emulator import EmulatedServo, Motion, ServoPty
from flm_sensors.daq_emulator import DaqEmulator
from flm_sensors.daq_settings import DaqSettings, daq_settings
from flm_sim.twin.core import Chunk, TwinEngine
from flm_sim.twin.parameters import twin_config, twin_settings

__all__ = ["EXTRAPOLATE_S", "HOLD_PERIODS", "LATE_RUN", "PHYSICS_EVERY_STEPS", "PHYSICS_PHASE_S",
           "SERVO_LOG_LIMIT", "STREAM_GAP_S", "EmulatedRig", "RigWiring", "build_rig"]

#: goals further apart than this [s] are not one stream: the rate estimate restarts
STREAM_GAP_S = 0.05
#: without a newer goal, the hold extrapolates this many goal periods (riding through the
#: host's jitter), then holds
HOLD_PERIODS = 5.0
#: the twin's own thread advances it to the present just after every this many DAQ sample
#: instants: a good part of the DAQ's bursts then find their samples computed (the physics
#: costs ~0.15 ms a call, mostly Python: every instant would be 15 % of a core)
PHYSICS_EVERY_STEPS = 2
#: how long after a sample's instant the twin's thread wakes for it [s]
PHYSICS_PHASE_S = 5e-5
#: late goals in a row that mean the driver's schedule moved
LATE_RUN = 3
#: entries of the servo's logs kept (goals, port levels, torque)
SERVO_LOG_LIMIT = 20000


@dataclass(frozen=True)
class RigWiring:
    """How the devices are set up, from the same parameter files the rig's nodes read: the
    servo's id, the hub's zero, the trigger port, and the DAQ's rate, frame and scaling."""

    servo_id: int
    zero_rad: float
    trigger_port: int
    control_period_s: float  # hub_driver's setpoint period
    daq: DaqSettings

    @classmethod
    def from_parameters(cls, hub_driver: Mapping[str, Any],
                        daq: Mapping[str, Any]) -> RigWiring:
        """ParameterError (a ValueError) names a bad parameter."""
        hub = hub_driver_settings(hub_driver)
        settings = daq_settings(daq)
        if settings.backend != "serial":
            raise ValueError(f"daq backend {settings.backend!r}: the emulated rig has a "
                             "`serial` DAQ (set daq.backend to serial)")
        return cls(hub.servo_id, hub.zero, hub.trigger_port, 1.0 / hub.control_rate_hz, settings)


#: how far past the twin's last step the servo's readback follows the hub's rate [s]
EXTRAPOLATE_S = 0.01


class _TwinMotion(Motion):
    """The servo's response to its goals: the twin's hub."""

    def __init__(self, rig: EmulatedRig) -> None:
        super().__init__()
        self._rig = rig

    def on_goal(self, now: float, goal: int) -> None:
        self._rig.on_goal(now, goal)

    def state(self, now: float) -> tuple[int, float, float]:
        return self._rig.servo_state(now)


class EmulatedRig:
    """Start it, hand :attr:`servo_path` to hub_driver and :attr:`daq_path` to daq."""

    def __init__(self, engine: TwinEngine, wiring: RigWiring,
                 servo_clock: Callable[[], float] = time.monotonic) -> None:
        """``servo_clock``: the servo's (and its goals') time line; a test's simulated clock,
        with :meth:`start` ``stepped``, makes the rig advance only when told."""
        if abs(engine.dt * wiring.daq.rate_hz - 1.0) > 1e-9:
            raise ValueError(f"the twin steps at {1 / engine.dt:g} Hz but the DAQ samples at "
                             f"{wiring.daq.rate_hz:g} Hz: they must be one")
        if engine.control_every != 1:
            raise ValueError("the twin must output the hub at every step (control rate = DAQ "
                             "rate)")
        self.engine = engine
        self.wiring = wiring
        self.table = LEGACY_PRO_H54
        self._lock = threading.Lock()  # the twin: held by whichever thread advances it
        self._goal_lock = threading.Lock()  # the goals' grid; never held during physics
        # goals placed but not yet handed to the twin: the servo's thread never waits for a
        # burst's physics (its driver's read timeout is a few ms); the next advance takes them
        self._pending: deque[tuple[float, tuple[float, float, float], float]] = deque()
        self._noise = np.random.default_rng(engine.settings.noise_seed)  # the DAQ's thread's
        self._burst_k0 = 0  # the DAQ's present burst: its first sample, the lasers' readings
        self._burst: FloatArray = np.zeros((0, 2))
        # the hub's latest step: time, angle, rate, torque
        self._hub = (0.0, 0.0, 0.0, 0.0)
        self._goal_history: list[tuple[float, float]] = []  # the last goals: (sim time, angle)
        self._late = 0  # goals in a row that came more than half a period late
        # the last goals' arrival times and spacing (the driver's period, measured)
        self._arrivals: deque[float] = deque(maxlen=2)
        self._gaps: deque[float] = deque(maxlen=64)
        self.goals = 0
        self.servo = EmulatedServo(self.table, wiring.servo_id, motion=_TwinMotion(self),
                                   clock=servo_clock, log_limit=SERVO_LOG_LIMIT)
        self.daq = DaqEmulator(self._signals, wiring.daq.rate_hz, log_frames=False)
        self._servo_pty: ServoPty | None = None
        self._running = False
        self._physics: threading.Thread | None = None

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self, stepped: bool = False) -> None:
        """The devices and the twin's thread; ``stepped``: the servo only, its simulated time 0
        the twin's, the twin advanced by the caller (:meth:`advance_to`), no DAQ."""
        # the first steps compile the kernels (seconds): not while the driver waits for a reply
        TwinEngine(self.engine.config, self.engine.settings).advance(2)
        if not stepped:
            self.daq.start()
            self._running = True
            self._physics = threading.Thread(target=self._run_physics, name="twin",
                                             daemon=True)
            self._physics.start()
        self._servo_pty = ServoPty([self.servo])

    @property
    def servo_path(self) -> str:
        """The emulated servo's pseudo-terminal (or its link's path)."""
        if self._servo_pty is None:
            raise RuntimeError("the emulated rig is not started")
        return self._servo_pty.path

    @property
    def daq_path(self) -> str:
        """The emulated DAQ's pseudo-terminal."""
        return self.daq.path

    def close(self) -> None:
        """Stop the devices and the physics."""
        self._running = False
        if self._servo_pty is not None:
            self._servo_pty.close()
        self.daq.close()
        if self._physics is not None:
            self._physics.join(timeout=1.0)

    def unplug_servo(self) -> None:
        """Pull the servo's USB adapter (the fault drill): the driver gets EIO."""
        if self._servo_pty is not None:
            self._servo_pty.unplug()

    def __enter__(self) -> EmulatedRig:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the twin ----------------------------------------------------------------------------
    @property
    def t0(self) -> float:
        """time.monotonic() of simulated time 0: the DAQ's first sample (set before its thread
        runs)."""
        return self.daq.start_time

    def sim_time(self, monotonic: float) -> float:
        """The simulation time [s] of a monotonic instant."""
        return monotonic - self.t0

    def _run_physics(self) -> None:
        """The twin kept at the present, off the devices' threads: the DAQ sends each sample
        when its instant comes (its values were computed a lag before), and the servo answers
        from the last step's state."""
        dt = self.engine.dt
        while self._running:
            with self._lock:
                self._advance_to(self.sim_time(time.monotonic()))
            now = self.sim_time(time.monotonic())
            wake = (math.floor(now / dt / PHYSICS_EVERY_STEPS) + 1) * PHYSICS_EVERY_STEPS * dt
            time.sleep(max(0.0, wake + PHYSICS_PHASE_S - now))

    def advance_to(self, t: float) -> Chunk | None:
        """(stepped) Simulate up to the last step at or before ``t`` [s of simulated time] with
        the goals the servo got so far; what the twin produced, None if no step was due."""
        with self._lock:
            return self._advance_to(t)

    def _advance_to(self, t: float) -> Chunk | None:
        """Simulate up to the last step at or before ``t`` (lock held)."""
        self._hand_over_goals()
        steps = math.floor(t / self.engine.dt + 1e-9) - self.engine.step
        if steps <= 0:
            return None
        chunk = self.engine.advance(steps)
        if len(chunk.joint_t):
            angle, rate, torque = chunk.joint[-1]
            self._hub = (float(chunk.joint_t[-1]), float(angle), float(rate), float(torque))
        return chunk

    def _hand_over_goals(self) -> None:
        """The goals placed since the last advance, to the twin (twin lock held)."""
        while self._pending:
            at, motion, hold = self._pending.popleft()
            self.engine.follow_setpoint(at, *motion, hold)

    def on_goal(self, now: float, goal: int) -> None:
        """The servo accepted a goal position at ``now`` (time.monotonic())."""
        t = self.sim_time(now)
        angle = goal * self.table.rad_per_pulse - self.wiring.zero_rad
        # no physics here, nor a wait for it: the servo's thread must answer within the
        # driver's timeouts; whoever advances the twin next hands it the goals first
        with self._goal_lock:
            self._pending.append(self._place_goal(t, angle))
            self.goals += 1

    def _place_goal(self, t: float, angle: float) -> tuple[float, tuple[float, float, float],
                                                          float]:
        """Where a goal arriving at ``t`` belongs in time, the hub's (angle, rate, acceleration)
        there, and how long to extrapolate it.

        hub_driver sends samples of its curve taken on its control schedule (hub_driver.yaml's
        ``control_rate_hz``); each arrives with the host's jitter. So each goal is placed one
        period after the last, the grid's phase following the arrivals slowly (a run of
        arrivals more than half a period late moves it: the driver's schedule moved), and the
        cubic through the last four samples gives rate and acceleration: a smooth hub,
        as a servo's own loop makes of its goals. A gap of more than ``STREAM_GAP_S`` starts a
        new stream: the hub holds."""
        period = self._goal_period(t)
        history = self._goal_history
        if history and not 0.0 < t - history[-1][0] < STREAM_GAP_S:
            history.clear()
        if not history:
            history.append((t, angle))
            return t, (angle, 0.0, 0.0), 0.0
        error = t - (history[-1][0] + period)
        # a goal sent late still holds the curve at its slot; only a run of late ones means
        # the driver's schedule moved (it restarts its grid when far behind): then follow it
        self._late = self._late + 1 if error > 0.5 * period else 0
        at = t if self._late >= LATE_RUN else history[-1][0] + period + 0.05 * min(
            error, 0.5 * period)
        # never ahead of the goal's arrival by more than half a period: goals that come faster
        # than the period assumed (a driver at another rate) keep the grid on their time
        at = min(at, t + 0.5 * period)
        if error > 0.5 * period and len(history) >= 2 and self._late < LATE_RUN:
            # late, or after slots the driver dropped (a cycle held up more than a period:
            # the next goal is a later slot's, on time): the goal's own angle tells which,
            # against the curve the last goals extrapolate to each candidate slot
            rate = (history[-1][1] - history[-2][1]) / max(history[-1][0] - history[-2][0],
                                                           1e-9)
            slots = range(1, max(2, round((t - history[-1][0]) / period) + 1) + 1)
            best = min(slots, key=lambda n: abs(history[-1][1] + rate * n * period - angle))
            if best > 1:
                at, self._late = history[-1][0] + best * period, 0
        history.append((at, angle))
        del history[:-4]
        g = [a for _, a in history]
        if len(g) < 4:
            return at, (angle, (g[-1] - g[-2]) / period, 0.0), HOLD_PERIODS * period
        # the cubic through the last four samples, its derivatives at the newest (Newton's
        # backward differences); the acceleration then does not lag by a period, as a
        # parabola's would, and the jerk (too noisy from whole pulses) is left out
        d1 = g[3] - g[2]
        d2 = g[3] - 2.0 * g[2] + g[1]
        d3 = g[3] - 3.0 * g[2] + 3.0 * g[1] - g[0]
        rate = (d1 + d2 / 2.0 + d3 / 3.0) / period
        accel = (d2 + d3) / period**2
        return at, (angle, rate, accel), HOLD_PERIODS * period

    def _goal_period(self, t: float) -> float:
        """The driver's setpoint period: hub_driver.yaml's, unless the goals come at another
        one (a bringup with a vibration controller runs the driver at the controller's 500 Hz):
        then the median of the last arrivals' spacing, so that the cubic's rate and
        acceleration are the driver's curve's, not twice them."""
        configured = self.wiring.control_period_s
        arrivals = self._arrivals
        if arrivals and 0.0 < t - arrivals[-1] < STREAM_GAP_S:
            self._gaps.append(t - arrivals[-1])
        arrivals.append(t)
        if len(self._gaps) < 4:
            return configured
        measured = float(np.median(self._gaps))
        return measured if abs(measured - configured) > 0.25 * configured else configured

    def servo_state(self, now: float) -> tuple[int, float, float]:
        """Present position [pulses], velocity [pulses/s] and current [A] at ``now``."""
        t = self.sim_time(now)
        t_hub, angle, rate, torque = self._hub  # one tuple: read whole without the lock
        # since the twin's thread last advanced it (a period or a physics call ago) the hub
        # moves on at its rate, for at most EXTRAPOLATE_S: a twin held up longer (a starved
        # host) holds its last angle, where extrapolating a move's 1.4 rad/s over seconds
        # read back -389 deg under load
        ahead = min(max(0.0, t - t_hub), EXTRAPOLATE_S)
        position = angle + rate * ahead + self.wiring.zero_rad
        return (round(position / self.table.rad_per_pulse), rate / self.table.rad_per_pulse,
                torque / TORQUE_PER_AMP)

    # -- the DAQ -----------------------------------------------------------------------------
    def _trigger_level(self, monotonic: float) -> int:
        """The servo's trigger output as it was at ``monotonic`` (from its log of levels)."""
        port = self.wiring.trigger_port
        lock = self._servo_pty.locked() if self._servo_pty is not None else threading.Lock()
        with lock:
            for at, p, level in reversed(self.servo.log.ports):
                if p == port and at <= monotonic:
                    return 1 if level else 0
        return 0

    def _laser_readings(self, k: int) -> FloatArray:
        """The lasers' readings [m] in DAQ sample ``k``, computed for the whole burst it opens
        (every sample due now) at its first: numpy's overhead is per call."""
        i = k - self._burst_k0
        if 0 <= i < len(self._burst):
            reading: FloatArray = self._burst[i]
            return reading
        dt = self.engine.dt
        last = max(k, math.floor(self.sim_time(time.monotonic()) / dt + 1e-9))
        at = np.arange(k, last + 1) * dt
        # measured an output lag ago: mostly simulated already by the twin's thread
        readings = self.engine.laser_readings(at, self._noise)
        if readings is None:
            # the twin's thread is held up, or the lag is switched off: the rest of the burst
            # here at once, up to the present, never beyond
            with self._lock:
                self._advance_to(max(at[-1], self.sim_time(time.monotonic())))
            readings = self.engine.laser_readings(at, self._noise)
        assert readings is not None  # simulated up to the burst: measured at or before it
        self._burst_k0, self._burst = k, readings
        first: FloatArray = readings[0]
        return first

    def _signals(self, t: float) -> tuple[tuple[int, ...], int]:
        """One DAQ sample at simulated time ``t``: ADC counts per channel, digital bits."""
        settings = self.wiring.daq
        digital = self._trigger_level(self.t0 + t) << settings.trigger_bit
        tip, mid = self._laser_readings(round(t * settings.rate_hz))
        counts = [0] * settings.serial_channels
        for laser, value in (("tip", tip), ("mid", mid)):
            counts[settings.adc_channel[laser]] = settings.scaling[laser].counts_for_reading(
                float(value), settings.adc)
        return tuple(counts), digital


def build_rig(twin: Mapping[str, Any], hub_driver: Mapping[str, Any],
              daq: Mapping[str, Any],
              servo_clock: Callable[[], float] = time.monotonic) -> EmulatedRig:
    """The rig from the three nodes' parameters (twin.yaml's, hub_driver.yaml's, daq.yaml's).
    The twin steps at the DAQ's rate. ConfigError / ParameterError name a bad parameter."""
    wiring = RigWiring.from_parameters(hub_driver, daq)
    values = dict(twin)
    config = twin_config(values)
    rate = wiring.daq.rate_hz
    settings = replace(twin_settings(values, config), daq_rate_hz=rate, control_rate_hz=rate)
    return EmulatedRig(TwinEngine(config, settings), wiring, servo_clock)
