"""`flm info BAG`: topics, counts, rates, gaps, the rig's set-up and the stored run
configuration. Pure.

Rates and gaps are those of the header stamps for the types that have one, else of the bag's
receive times."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from flm_analysis.bag_setup import bag_setup
from flm_common.bag.reader import BagError, header_stamps, open_bag
from flm_common.rig_setup import RigSetup

__all__ = ["GAP_FACTOR", "bag_info", "info_text"]

#: a gap is a step between messages of more than this many times the topic's median step
GAP_FACTOR = 3.0


def bag_info(path: Path) -> dict[str, Any]:
    """What ``flm info`` says of a bag: storage, topics with counts and rates, duration, whether it
    was cut, its set-up."""
    bag = open_bag(path)
    topics = []
    for topic, msgtype in sorted(bag.topics.items()):
        if topic in bag.aliases:  # the same topic under its recorded (namespaced) name
            continue
        raw = bag.raw(topic)
        stamps = raw[0]
        row: dict[str, Any] = {"topic": topic, "type": msgtype, "count": len(stamps)}
        # a DAQ publishes its samples in bursts as they arrive: their rate and gaps are those
        # of the header stamps (when they were sampled), not of the bag's receive times
        sampled = header_stamps(bag, topic, raw)
        row["rate_from"] = "header" if sampled is not None else "receipt"
        if sampled is not None:
            stamps = np.sort(sampled)
        if len(stamps) > 2:
            steps = np.diff(stamps) * 1e-9
            median = float(np.median(steps))
            row["rate_hz"] = 1.0 / median if median > 0 else float("nan")
            big = steps > GAP_FACTOR * median
            row["gaps"] = int(big.sum())
            row["largest_gap_s"] = float(steps.max())
        topics.append(row)
    starts = [s for s in (bag.raw(t)[0] for t in bag.topics) if len(s)]
    if not starts:  # a recording cut before its first chunk reached the disk, say
        raise BagError(f"{bag.path}: holds no readable message"
                       + (" (cut short: no complete chunk)" if bag.truncated else ""))
    times = np.concatenate(starts)
    setup, source = bag_setup(bag.custom_data, str(bag.path))
    return {"path": str(bag.path), "storage": bag.storage, "truncated": bag.truncated,
            "setup": asdict(setup) if setup is not None else None, "setup_from": source,
            "damaged": bag.corrupt,
            "duration_s": float((times.max() - times.min()) * 1e-9) if len(times) else 0.0,
            "topics": topics, "config": bag.custom_data}


def info_text(info: Mapping[str, Any]) -> str:
    """``flm info``'s result as the text it prints."""
    lines = [f"{info['path']} ({info['storage']}"
             + (", cut short: read up to its end" if info["truncated"] else "")
             + f"), {info['duration_s']:.3f} s"]
    lines += [f"  warning: {line}" for line in info.get("damaged", [])]
    for t in info["topics"]:
        rate = f"{t['rate_hz']:9.1f} Hz" if "rate_hz" in t else " " * 12
        gaps = f"{t.get('gaps', 0)} gaps (largest {t['largest_gap_s']:.3f} s)" \
            if "gaps" in t else ""
        lines.append(f"  {t['topic']:24} {t['type']:36} {t['count']:8d}  {rate}  {gaps}")
    setup = info.get("setup")
    if setup is not None:
        lines.append(f"set-up ({info['setup_from']}): {RigSetup(**setup).describe()}")
    else:
        lines.append("set-up: not stored (flm compare --against-twin needs --setup FILE, or "
                     "--pairs and --payload)")
    if info["config"]:
        lines.append("run configuration:")
        lines += [f"  {k}: {v.strip().replace(chr(10), '; ')}"
                  for k, v in sorted(info["config"].items())]
    return "\n".join(lines)
