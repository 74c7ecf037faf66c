"""`flm view` against a live twin: what a Foxglove client receives of what the twin published.

A live twin (the rig's stand-in) publishes in /flm; `flm view` (the product, at normal
priority) serves it; two measuring clients run at SCHED_FIFO so that the machine's load starves
neither the source nor the measurement, only the product:

- the reference: an rclpy subscriber (EventsExecutor, raw bytes, the recorder's history) of
  every viewed topic, keeping each message's header stamp;
- the client: Foxglove's own client library, ``FoxgloveClient`` of ``@foxglove/ws-protocol``
  (benchmarks/view_client, installed with npm on first use), subscribed to the same topics.

Per topic: delivered = the client's messages / the reference's, over the stamps both windows
cover; latency = the client's arrival wall time - the message's header stamp (the twin stamps
with the wall clock). Once idle, once with two CPU-bound processes per core. Target: 100 %
delivered in both.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from common import ROOT, executable, save

RUN_S = float(os.environ.get("BENCH_VIEW_S", "60"))
TARGET = 1.0
CLIENT_DIR = ROOT / "benchmarks" / "view_client"
#: the topics compared: every viewed topic whose messages carry a header
TOPICS = ("laser/tip", "laser/mid", "joint_states", "hub/reference", "twin/cable_tensions",
          "twin/deflection_curve", "twin/cables", "trigger")
NAMESPACE = "/flm"
FIFO = ["chrt", "-f", "20"]


def node_client() -> Path:
    """benchmarks/view_client with its node_modules (npm install on first use)."""
    if not (CLIENT_DIR / "node_modules" / "@foxglove" / "ws-protocol").exists():
        subprocess.run(["npm", "install", "--no-audit", "--no-fund", "--silent"],
                       cwd=CLIENT_DIR, check=True)
    return CLIENT_DIR / "client.js"


def reference(out: str, seconds: float) -> None:
    """The reference subscriber (run as its own process, at SCHED_FIFO)."""
    import rclpy
    from rclpy.experimental import EventsExecutor

    from flm_bringup.foxglove_view import VIEWED
    from flm_common.ros_qos import message_class, reader_qos
    from flm_common.stamps import header_stamp_ns

    rclpy.init()
    node = rclpy.create_node("bench_view_reference", namespace=NAMESPACE)
    got: dict[str, list[str]] = {}
    wanted = [s for s in VIEWED if s.name in TOPICS]

    def keeper(topic: str):  # noqa: ANN202
        stamps = got.setdefault(f"{NAMESPACE}/{topic}", [])

        def keep(data: bytes) -> None:
            stamps.append(str(header_stamp_ns(data)))
        return keep

    for spec in wanted:
        node.create_subscription(message_class(spec.msg_type), spec.name, keeper(spec.name),
                                 reader_qos(spec), raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.1)
    Path(out).write_text(json.dumps(got))
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


def hog() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def phase(name: str, load: int, env: dict[str, str], client: Path) -> dict[str, object]:
    hogs = [hog() for _ in range(load)]
    tmp = Path(tempfile.mkdtemp(prefix="bench_view_"))
    view = subprocess.Popen([executable("flm"), "view", "--port", "0"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    procs: list[subprocess.Popen] = [view]
    try:
        line = view.stdout.readline()
        match = re.search(r"ws://[\d.]+:(\d+)", line)
        assert match, f"flm view did not start: {line}"
        port = match.group(1)
        span = RUN_S + 4.0
        ref = subprocess.Popen([*FIFO, sys.executable, __file__, "--reference",
                                str(tmp / "ref.json"), str(span)], env=env)
        cli = subprocess.Popen([*FIFO, "node", str(client), f"ws://127.0.0.1:{port}",
                                str(tmp / "client.json"), str(span),
                                *(f"{NAMESPACE}/{t}" for t in TOPICS)], env=env)
        procs += [ref, cli]
        ref.wait(timeout=span + 60)
        cli.wait(timeout=span + 60)
        view.send_signal(signal.SIGINT)
        summary = view.communicate(timeout=30)[0]
        ref_got = json.loads((tmp / "ref.json").read_text())
        cli_got = json.loads((tmp / "client.json").read_text())
    finally:
        for p in procs + hogs:
            if p.poll() is None:
                p.kill()
                p.wait()
    rows: dict[str, object] = {}
    worst = 1.0
    for topic in sorted(ref_got):
        stamps = [int(s) for s in ref_got[topic]]
        if len(stamps) < 2:
            continue
        # the window both saw: from the later start to the earlier end, 1 s inside each
        arrivals = cli_got.get(topic, [])
        client_stamps = [int(s) for s, _ in arrivals]
        lo = max(min(stamps), min(client_stamps, default=min(stamps))) + 10**9
        hi = min(max(stamps), max(client_stamps, default=max(stamps))) - 10**9
        published = Counter(s for s in stamps if lo <= s <= hi)
        received = Counter(s for s in client_stamps if lo <= s <= hi)
        n_pub = sum(published.values())
        if n_pub == 0:
            continue
        delivered = sum((received & published).values()) / n_pub
        lat = sorted((a - s) / 1e6 for s, a in ((int(s), a) for s, a in arrivals)
                     if lo <= s <= hi)
        row = {"published": n_pub, "delivered": delivered}
        if lat:
            row |= {"latency_p50_ms": lat[len(lat) // 2],
                    "latency_p99_ms": lat[min(len(lat) - 1, int(0.99 * len(lat)))],
                    "latency_max_ms": lat[-1]}
        rows[topic] = row
        worst = min(worst, delivered)
    print(f"{name} ({load} CPU-bound processes beside it; flm view at normal priority, the twin "
          f"and both clients at SCHED_FIFO), {RUN_S:.0f} s:")
    for topic, row in rows.items():
        lat = (f", latency p50 {row['latency_p50_ms']:.1f} / p99 {row['latency_p99_ms']:.1f} / "
               f"max {row['latency_max_ms']:.1f} ms") if "latency_p50_ms" in row else ""
        print(f"  {topic:28s} {row['delivered']:8.2%} of {row['published']:6d} published"
              f"{lat}")
    verdict = "met" if worst >= TARGET else "NOT met"
    print(f"  worst delivered {worst:.2%} (target {TARGET:.0%}: {verdict})")
    print(f"  flm view's own count: {summary.strip().splitlines()[-1] if summary else ''}")
    return {"load": load, "topics": rows, "worst_delivered": worst}


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--reference":
        reference(sys.argv[2], float(sys.argv[3]))
        return 0
    client = node_client()
    env = dict(os.environ, ROS_DOMAIN_ID=str(120 + os.getpid() % 50),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    twin = subprocess.Popen([*FIFO, executable("twin"), "--ros-args", "-r",
                             f"__ns:={NAMESPACE}"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(3.0)  # the twin's start-up (not measured: the window starts later)
        results = {"idle": phase("idle", 0, env, client),
                   "loaded": phase("loaded", 2 * (os.cpu_count() or 2), env, client)}
    finally:
        twin.send_signal(signal.SIGINT)
        try:
            twin.wait(timeout=20)
        except subprocess.TimeoutExpired:
            twin.kill()
    save("bench_view", results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
