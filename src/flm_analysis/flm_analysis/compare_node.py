"""`compare`: live runs compared as they happen. Each move seen on the contract's topics (the
trigger's rising edge to its falling edge, plus ``after_s`` of residual) becomes a run; its
figures (flm_analysis.run_metrics) are logged, published on /diagnostics and written under
``out/move_NNN`` as flm compare writes them, next to ``reference`` (a bag) when one is given.
Works the same against the rig, the twin or a replay."""

from __future__ import annotations

import threading
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState, Range, TimeReference

from flm_analysis.compare import write_report
from flm_analysis.run_metrics import metrics
from flm_common import contract
from flm_common.bag.moves import BASELINE_S, Run, build_run, load_run
from flm_common.bag.reader import BagError
from flm_common.diagnostics import OK, publish_guarded
from flm_common.diagnostics import report as status_report
from flm_common.node_main import StartupError, parameter_usage, run_node
from flm_common.parameter_table import Param, ParameterError, check_values
from flm_common.ros_parameters import declare_parameters
from flm_common.ros_qos import qos_profile
from flm_common.stamps import to_ns

__all__ = ["HISTORY_S", "PARAMETERS", "CompareNode", "main"]

PARAMETERS: tuple[Param, ...] = (
    Param("reference", "", "a bag to compare each live move with (empty: none)"),
    Param("out", "out/live", "where each move's report goes (out/live/move_001, ...)"),
    Param("after_s", 3.0, "residual vibration kept after a move's falling edge [s]", 0.5, 60.0),
)
#: samples kept before a rising edge [s]: the baseline's window and a margin
HISTORY_S = 2 * BASELINE_S + 0.5


def _ns(stamp: Any) -> int:
    return to_ns(stamp)


class CompareNode(Node):
    """The ``compare`` node: each live move's figures from the lasers and joint states, against the
    twin's, on /diagnostics."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("compare", **kwargs)
        try:
            self.values = check_values(PARAMETERS, declare_parameters(self, PARAMETERS),
                                       "compare")
            self.reference: Run | None = (load_run(self.values["reference"])
                                          if self.values["reference"] else None)
        except (ParameterError, BagError) as exc:
            raise StartupError(str(exc)) from exc
        self.out = Path(self.values["out"])
        self.after_ns = round(1e9 * float(self.values["after_s"]))
        self._lock = threading.Lock()
        self.samples: dict[str, deque[tuple[int, float]]] = {
            k: deque() for k in ("tip", "mid", "hub", "ref")}
        self.edges: list[tuple[int, bool]] = []
        self.moves = 0
        self.results: list[dict[str, Any]] = []
        for laser, spec in (("tip", contract.TOPIC_LASER_TIP), ("mid", contract.TOPIC_LASER_MID)):
            self.create_subscription(Range, spec.name, self._keep_range(laser), qos_profile(spec))
        for key, spec in (("hub", contract.TOPIC_JOINT_STATES),
                          ("ref", contract.TOPIC_HUB_REFERENCE)):
            self.create_subscription(JointState, spec.name, self._keep_joint(key),
                                     qos_profile(spec))
        self.create_subscription(TimeReference, contract.TOPIC_TRIGGER.name, self._on_edge,
                                 qos_profile(contract.TOPIC_TRIGGER))
        self.diagnostics = self.create_publisher(DiagnosticArray,
                                                 contract.TOPIC_DIAGNOSTICS.name,
                                                 qos_profile(contract.TOPIC_DIAGNOSTICS))

    def _keep_range(self, laser: str) -> Any:
        def keep(msg: Range) -> None:
            stamp = _ns(msg.header.stamp)
            with self._lock:
                self.samples[laser].append((stamp, float(msg.range)))
            if laser == "tip":
                self._maybe_finish(stamp)
        return keep

    def _keep_joint(self, key: str) -> Any:
        def keep(msg: JointState) -> None:
            if msg.position:
                with self._lock:
                    self.samples[key].append((_ns(msg.header.stamp), float(msg.position[0])))
        return keep

    def _on_edge(self, msg: TimeReference) -> None:
        with self._lock:
            self.edges.append((_ns(msg.header.stamp), msg.source == contract.TRIGGER_RISING))

    def _maybe_finish(self, now: int) -> None:
        with self._lock:
            rising = [t for t, up in self.edges if up]
            falling = [t for t, up in self.edges if not up]
            if not rising:
                self._trim(now - round(HISTORY_S * 1e9))
                return
            t0 = rising[0]
            ends = [t for t in falling if t > t0]
            if not ends or now < ends[0] + self.after_ns:
                return
            t1 = ends[0]
            window = {k: [(t, v) for t, v in d if t0 - HISTORY_S * 1e9 <= t <= t1 + self.after_ns]
                      for k, d in self.samples.items()}
            edges = [(t0, True), (t1, False)]
            self.edges = [(t, up) for t, up in self.edges if t > t1]
            self._trim(t1 + self.after_ns - round(HISTORY_S * 1e9))
        self._analyse(window, edges)

    def _trim(self, before: int) -> None:
        for d in self.samples.values():
            while d and d[0][0] < before:
                d.popleft()

    def _analyse(self, window: dict[str, list[tuple[int, float]]],
                 edges: list[tuple[int, bool]]) -> None:
        self.moves += 1
        name = f"move_{self.moves:03d}"

        def series(key: str) -> tuple[np.ndarray, np.ndarray] | None:
            if not window[key]:
                return None
            t, v = zip(*window[key], strict=True)
            return np.array(t, dtype=np.int64), np.array(v)

        try:
            run = build_run(name, f"live move {self.moves}", edges,
                            {"tip": series("tip"), "mid": series("mid")},  # type: ignore[dict-item]
                            series("hub"), series("ref"))
        except (BagError, TypeError) as exc:
            self.get_logger().error(f"{name}: {exc}")
            return
        runs = [self.reference, run] if self.reference is not None else [run]
        results = [metrics(r) for r in runs]
        report = write_report(runs, results, self.out / name)
        m = results[-1]
        self.results.append(report)
        self.get_logger().info(
            f"{name}: peak tip {m.peak_mm['tip']:.3f} mm, mid {m.peak_mm['mid']:.3f} mm, "
            f"residual {m.residual_mm['tip']:.3f} mm, {m.frequency_hz:.2f} Hz, zeta "
            f"{m.damping_ratio:.4f}; report {self.out / name / 'report.md'}")
        values = {k: f"{v:.4f}" for k, v in (
            ("peak_tip_mm", m.peak_mm["tip"]), ("peak_mid_mm", m.peak_mm["mid"]),
            ("residual_tip_mm", m.residual_mm["tip"]), ("frequency_hz", m.frequency_hz),
            ("damping_ratio", m.damping_ratio), ("settling_tip_s", m.settling_s["tip"]))}
        publish_guarded(self, self.diagnostics,
                        status_report(self, "last move", "compare", OK, name, values))


def main(args: list[str] | None = None) -> int:
    """Run the compare node; the exit status."""
    return run_node(CompareNode, args, usage=parameter_usage("compare", __doc__, PARAMETERS),
                    executor=EventsExecutor)


if __name__ == "__main__":
    raise SystemExit(main())
