"""Published and independently computed numbers the twin is checked and reported against.

Sources (docs/sources.md): the paper (section 1: its Sections 3.3 and 4) and the independent
Euler-Bernoulli, beam finite-element and chain computations of section 7 (nominal steel,
0.18 kg payload, clamp on the hub).
"""

from __future__ import annotations

import math

from flm_common.trajectory import Move345

__all__ = ["EULER_BERNOULLI_HZ", "PAPER_ANSYS_HZ", "PAPER_HAMMER_HZ", "PAPER_MOVE",
           "PAPER_SECOND_PAIR_X"]

#: The paper's fundamental frequencies [Hz] for 0, 1 and 2 pairs.
PAPER_ANSYS_HZ = (1.191, 6.244, 12.466)
PAPER_HAMMER_HZ = (1.356, 6.66, 12.31)
#: Euler-Bernoulli fundamental frequency [Hz]: no cables, and one pair taut.
EULER_BERNOULLI_HZ = {"no_cables": 2.152, "one_pair_taut": 20.606}
#: The paper's move: 45 deg in 1 s from rest.
PAPER_MOVE = Move345(0.0, math.pi / 4.0, 1.0)
#: Where the paper attaches the second pair [m].
PAPER_SECOND_PAIR_X = 0.3
