"""The grid of configurations the design outputs are checked on: both presets, 0, 1
and 2 pairs, two payloads, four pretensions (none; 1 N, which a cable loses in the move; 5 and
20 N, taut throughout; 20 N brings the paper preset's pair near buckling)."""

import itertools

from flm_sim.physics.config import preset

PRETENSIONS_N = (0.0, 1.0, 5.0, 20.0)
GRID = [(name, pairs, payload, t0)
        for name, pairs, payload in itertools.product(("nominal", "paper"), (0, 1, 2),
                                                       (0.06, 0.18))
        for t0 in (PRETENSIONS_N if pairs else (0.0,))]


def grid_config(name, pairs, payload, t0, **more):
    """The twin configuration of a grid case (``more``: further overrides)."""
    return preset(name, {"cables.pairs": pairs, "payload.mass": payload,
                         "cables.pretension": t0, **more})


def grid_id(case):
    """A grid case's test id."""
    return "{}-{}p-{}kg-{}N".format(*case)
