"""`flm compare --against-twin`: each recorded run next to the twin running the same move.

The twin is built from the run's set-up (flm_analysis.bag_setup): the one the user gives
(``--setup FILE``, ``--pairs``, ``--payload``), else the twin's own parameters (``node.twin``)
when the bag was recorded from the twin, else the set-up the bag stores. A bag that says
nothing of its set-up, with nothing given, is refused: the twin is never a guess. The move is
the run's: its hub rotation (from joint_states, else 45 deg) in the trigger's rising-to-falling
time."""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from pathlib import Path

from flm_analysis.bag_setup import GivenSetup, twin_values
from flm_common.bag.moves import Run, load_run
from flm_common.bag.reader import BagError

__all__ = ["MOVE_AT_S", "twin_runs"]

MOVE_AT_S = 0.5


def twin_runs(runs: Sequence[Run], folder: Path, given: GivenSetup) -> list[Run]:
    """The twin's run of each recorded run's own move and set-up (or of ``given``), written under
    ``folder``: what ``flm compare --against-twin`` sets beside each bag."""
    from flm_sim.physics.config import ConfigError
    from flm_sim.twin.bag import write_scenario

    every = [twin_values(run, given) for run in runs]  # each refusal before any twin runs
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    out = []
    for k, (run, values) in enumerate(zip(runs, every, strict=True)):
        path = folder / f"twin_{k:03d}_{run.name}"  # a bag given twice runs twice
        t_end = MOVE_AT_S + max(float(run.t["tip"][-1]), run.move_s + 0.5)
        try:
            write_scenario(path, values, t_end, MOVE_AT_S)
        except (ConfigError, ValueError) as exc:
            raise BagError(f"{run.name}: the twin cannot run this bag's move: {exc}") from exc
        twin = load_run(path)
        twin.name = f"twin({run.name})"
        out.append(twin)
    return out
