"""``flm emulate``: the rig without hardware. A virtual H54 and a virtual serial DAQ on two
pseudo-terminals, backed by one twin simulation (flm_sim.emulation.rig), for hub_driver and daq
to run against exactly as on the lab PC. It prints the two device paths and the bringup command
that uses them, then runs until Ctrl-C / SIGTERM (or ``--duration``). SIGUSR1 pulls the
servo's adapter and SIGUSR2 the DAQ's (the fault drills)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from flm_common.cli_support import CliError, SubParsers

__all__ = ["DRIVER_LATENCY_TIMER_MS", "DRIVER_MAX_CONSECUTIVE_FAILURES",
           "DRIVER_STREAM_MISSED_CYCLES", "bringup_sets", "register"]

#: The emulated servo answers within a few ms on a busy host, not in a real one's 0.2 ms: the
#: driver's read timeout (2 x latency timer + 2 ms) is widened to 10 ms for it
DRIVER_LATENCY_TIMER_MS = 4
#: and its thread, which a loaded host holds up for tens of ms at times (a real servo never),
#: may miss that many cycles in a row (40 ms at 250 Hz) before the driver latches a fault
DRIVER_MAX_CONSECUTIVE_FAILURES = 10
#: the emulated DAQ delivers its samples in 4 ms bursts that such a host also holds up: a
#: vibration controller's setpoints, one burst apart, may miss that many of the driver's
#: cycles (24 ms at 250 Hz) before a controlled move falls back
DRIVER_STREAM_MISSED_CYCLES = 6


def bringup_sets(paths: dict[str, str]) -> list[str]:
    """The ``--set`` items that point ``flm bringup rig`` at the emulated devices."""
    return [f"hub_driver.port={paths['servo']}", f"daq.serial.port={paths['daq']}",
            f"hub_driver.latency_timer_ms={DRIVER_LATENCY_TIMER_MS}",
            f"hub_driver.max_consecutive_failures={DRIVER_MAX_CONSECUTIVE_FAILURES}",
            f"hub_driver.stream.missed_cycles={DRIVER_STREAM_MISSED_CYCLES}"]


def register(sub: SubParsers) -> None:
    """Add ``flm emulate`` to the command line."""
    from flm_sim.commands.options import add_model_options

    p = sub.add_parser("emulate", help="an emulated rig (H54 and serial DAQ on pseudo-terminals) "
                                       "backed by the twin, for hub_driver and daq")
    add_model_options(p)
    p.set_defaults(preset=None)  # twin.yaml's unless given
    p.add_argument("--config-dir", type=Path,
                   help="folder with hub_driver.yaml / daq.yaml / twin.yaml (as flm bringup's); "
                        "default: the packages' own")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a twin node parameter, e.g. laser.noise_m=0 (repeat)")
    p.add_argument("--links", type=Path, metavar="DIR",
                   help="also make DIR/servo and DIR/daq symlinks to the two devices")
    p.add_argument("--setup-out", type=Path, metavar="FILE",
                   help="where to write the set-up it emulates, for flm bringup rig --setup "
                        "(default: DIR/setup.yaml with --links, else out/emulate/setup.yaml)")
    p.add_argument("--duration", type=float, help="stop by itself after this many seconds")
    p.add_argument("--json", action="store_true",
                   help="print the device paths as one JSON line instead of the text")
    p.set_defaults(func=_emulate)


def _links(directory: Path, paths: dict[str, str]) -> dict[str, str]:
    directory.mkdir(parents=True, exist_ok=True)
    made = {}
    for name, target in paths.items():
        link = directory / name
        if link.is_symlink() or link.exists():
            if not link.is_symlink():
                raise CliError(f"{link} exists and is not a symlink; not replacing it")
            link.unlink()
        link.symlink_to(target)
        made[name] = str(link)
    return made


def _emulate(args: argparse.Namespace) -> int:
    from flm_sim.physics.kernel_cache import ensure_compiled

    ensure_compiled()
    from flm_common import contract
    from flm_common.parameter_table import ParameterError
    from flm_common.resources import node_config, node_parameters
    from flm_common.thread_timing import prompt_thread_switching
    from flm_sim.commands.simulate import twin_node_values
    from flm_sim.emulation.rig import build_rig
    from flm_sim.physics.config import ConfigError

    try:
        files = {node: node_config(package, node, args.config_dir) for package, node in
                 (("flm_driver", "hub_driver"), ("flm_sensors", "daq"), ("flm_sim", "twin"))}
        # what the bringup's nodes in /flm get from the same files
        values = {node: node_parameters(path, f"{contract.NAMESPACE}/{node}")
                  for node, path in files.items()}
        twin = twin_node_values(args, values["twin"])
        rig = build_rig(twin, values["hub_driver"], values["daq"])
    except (ConfigError, ParameterError, ValueError, FileNotFoundError) as exc:
        raise CliError(str(exc)) from exc
    if args.duration is not None and not args.duration > 0:
        raise CliError("--duration must be > 0")
    done = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        if signum == signal.SIGUSR1:
            print("flm emulate: servo unplugged (SIGUSR1)", file=sys.stderr, flush=True)
            rig.unplug_servo()
        elif signum == signal.SIGUSR2:
            print("flm emulate: DAQ unplugged (SIGUSR2)", file=sys.stderr, flush=True)
            rig.daq.unplug()
        else:
            done.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM,
                                                    signal.SIGUSR1, signal.SIGUSR2)}
    try:
        # the servo's replies are due within the driver's timeout while the DAQ's thread runs
        prompt_thread_switching()
        rig.start()
        paths = {"servo": rig.servo_path, "daq": rig.daq_path}
        if args.links is not None:
            paths = _links(args.links, paths)
        setup_file = _write_setup(args, rig, str(twin["preset"]))
        _announce(args, rig, paths, setup_file)
        done.wait(args.duration)
    finally:
        rig.close()
        for s, handler in old.items():
            signal.signal(s, handler)
    return 0


def _write_setup(args: argparse.Namespace, rig: Any, preset_name: str) -> str:
    """The set-up the emulated rig has mounted, as a bench's set-up file (flm_common.rig_setup):
    what the bringup's recorder stores with its bags and `flm compare --against-twin` uses."""
    from flm_sim.twin.setup import setup_of_config

    path = args.setup_out or ((args.links / "setup.yaml") if args.links is not None
                              else Path("out/emulate/setup.yaml"))
    setup = setup_of_config(rig.engine.config, preset_name, "flm emulate")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("# the set-up flm emulate emulates (docs/setup.md)\n" + setup.to_yaml())
    except OSError as exc:
        raise CliError(f"cannot write the set-up file {path}: {exc}") from exc
    return str(path)


def _announce(args: argparse.Namespace, rig: Any, paths: dict[str, str],
              setup_file: str) -> None:
    config, daq = rig.engine.config, rig.wiring.daq
    sets = bringup_sets(paths)
    if args.json:
        print(json.dumps({**paths, "bringup_sets": sets, "setup": setup_file,
                          "servo_id": rig.wiring.servo_id,
                          "rate_hz": daq.rate_hz,
                          "cable_pairs": config.cables.pairs,
                          "payload_kg": config.payload.mass, "hub_drive": config.hub.drive}),
              flush=True)
        return
    print(f"flm emulate: the rig is up on the twin ({config.cables.pairs} cable pair(s), "
          f"{config.payload.mass:g} kg payload, hub drive: {config.hub.drive})\n"
          f"  servo  {paths['servo']}  (H54-100-S500-R, legacy PRO table, Protocol 2.0, "
          f"id {rig.wiring.servo_id})\n"
          f"  daq    {paths['daq']}  (serial frames, {daq.rate_hz:g} Hz, "
          f"{daq.serial_channels} channels, trigger on bit {daq.trigger_bit})\n"
          "run the rig's nodes on it:\n"
          f"  flm bringup rig --setup {setup_file} "
          f"{' '.join('--set ' + item for item in sets)}\n"
          "Ctrl-C stops it; kill -USR1 / -USR2 unplugs the servo / the DAQ.", flush=True)
