"""The cable state a configuration is in for a move, decided once from its pretension and the
move's loads, so that every frequency the suite reports (flm modes, shape, linearize, sweep, the
twin's own shaper mode, the demo) describes the link the twin simulates. No rclpy.

The twin's cables are tension-only. A pair without pretension has one cable pulling at a time
(the other is slack on that side of the swing): the link sees one cable's stiffness whatever
the amplitude, so the ``one_cable`` linearization is its exact small-motion model. A pair with
pretension T0 keeps both cables taut as long as no cable's tension drops by T0: the ``taut``
linearization (both act, with T0's geometric stiffness) holds while the swing of tension stays
below T0. The swing comes from the linear model in the taut state, driven by the move's own
hub acceleration, where it is well below T0 (LINEAR_MARGIN); nearer, the twin's chain
(flm_sim.physics.chain) is run and its cable tensions decide: a cable that slackens in the move
leaves a residual the linear model does not know, and near buckling (BUCKLING_FRACTION) the
chain's second-order shortening adds to the swing (3x the linear one for the paper preset's
pair at 20 N). Where a cable goes slack after the move, the cables go slack on every swing and
the residual rings between the two linearizations' frequencies, amplitude-dependent: no linear
model is exact there, and this says so.

States (``CableState.state``):

- ``no_cables``: no pairs;
- ``one_cable``: no pretension, one cable of each pair pulls at a time (``one_cable`` variant);
- ``taut``: both cables of each pair taut through the move and after it (``taut``);
- ``slack_in_move``: a cable goes slack during the move, but every cable is taut again after
  it: the residual is the ``taut`` linearization's; the move's response is not quite;
- ``partly_slack``: a cable goes slack on the residual's swings too: between the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flm_common.arrays import FloatArray
from flm_common.input_shaper import ShapedMove
from flm_common.trajectory import Move345
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.linearization import (
    cable_terms,
    generalized_eigh,
    joint_matrix,
    linearize,
)

__all__ = ["BUCKLING_FRACTION", "DEFAULT_MOVE", "LINEAR_MARGIN", "SLACK_FRACTION", "STATES",
           "STEP_S", "WINDOW_S", "CableState", "HubMove", "cable_state", "hub_response",
           "state_from_tensions", "variant_for"]

STATES = ("no_cables", "one_cable", "taut", "slack_in_move", "partly_slack")
#: the move a state is decided for when none is given: the rig's default 3-4-5 move
DEFAULT_MOVE = Move345(0.0, math.radians(45.0), 1.0)
#: the window after the move in which the residual's swing of tension is taken [s]
WINDOW_S = 1.0
#: the linear model alone decides "taut" while every swing stays below this fraction of T0
LINEAR_MARGIN = 0.5
#: the chain decides where the pretension's compression has taken this fraction of the first
#: mode's stiffness (near buckling, where the chain's second-order terms add to the swing)
BUCKLING_FRACTION = 0.5
#: a cable whose tension falls to this fraction of T0 counts as going slack (the chain's own
#: tensions, sampled, touch zero only to within the sampling)
SLACK_FRACTION = 0.01
#: the linear model's time step [s] (the move's acceleration is held over each step)
STEP_S = 5e-4


#: a move the state is decided for: the 3-4-5 curve, shaped or not
HubMove = Move345 | ShapedMove


@dataclass(frozen=True)
class CableState:
    """A configuration's cable state for a move, and the figures it was decided on."""

    state: str
    #: the linearization that describes it (flm_sim.physics.linearization.VARIANTS)
    variant: str
    pretension_n: float
    #: the largest drop of any cable's tension from T0 during the move, and after it (in
    #: WINDOW_S) [N]: by the taut linear model, or the chain where it was run (0 without
    #: cables or pretension)
    swing_move_n: float
    swing_residual_n: float
    #: the largest drop by the taut linear model over the move and after it, slack or not: the
    #: pretension that would keep every cable taut, to first order [N]
    linear_swing_n: float = 0.0
    #: whether the twin's chain was run to decide (near slack or near buckling)
    by_chain: bool = False
    #: the fraction of the first mode's stiffness the pretension's compression takes away,
    #: 1 - (f(T0) / f(0+))^2 ~ P / P_critical: 1 at buckling
    buckling_fraction: float = 0.0

    @property
    def near_buckling(self) -> bool:
        """Whether the compression is past BUCKLING_FRACTION of the critical load: there a
        small move is linear only when much smaller (the chain's second-order terms grow as
        1 / (1 - P / P_critical))."""
        return self.buckling_fraction > BUCKLING_FRACTION

    @property
    def linear(self) -> bool:
        """Whether one linearization describes the residual (all but ``partly_slack``)."""
        return self.state != "partly_slack"

    def describe(self) -> str:
        """The state in words, with the figures it was decided on."""
        if self.state == "no_cables":
            return "no cables"
        if self.state == "one_cable":
            return ("one cable of each pair pulls at a time (no pretension: the other goes "
                    "slack), variant one_cable")
        swings = (f"pretension {self.pretension_n:.3g} N, largest tension swing "
                  f"{self.swing_move_n:.3g} N in the move, {self.swing_residual_n:.3g} N after")
        if self.near_buckling:
            swings += (f"; near buckling: the compression takes {100 * self.buckling_fraction:.0f}"
                       " % of the first mode's stiffness, so only small moves are linear")
        if self.state == "taut":
            return f"both cables of each pair taut throughout ({swings}), variant taut"
        if self.state == "slack_in_move":
            return (f"a cable goes slack during the move, all are taut after it ({swings}): the "
                    "residual is the taut variant's")
        return (f"the cables go slack on the residual's swings ({swings}): it rings between the "
                "one_cable and taut variants' frequencies, amplitude-dependent, so no linear "
                f"model is exact; a pretension above {self.linear_swing_n:.2g} N (the swing "
                "without slack) would keep them taut")


def variant_for(config: TwinConfig) -> str:
    """The linearization of small motions about rest: ``one_cable`` without pretension (one
    cable of each pair pulls at a time), else ``taut``."""
    return "one_cable" if config.cables.pairs and config.cables.pretension <= 0.0 else "taut"


def hub_response(config: TwinConfig, variant: str, move: HubMove, t_end: float,
                 step: float = STEP_S) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The linear model's segment angles beta (nt, N) and rates in the hub frame, from rest,
    under the hub's prescribed ``move`` (M beta'' + C beta' + K beta = -M 1 phi''), sampled
    every ``step`` to ``t_end``: times, angles, rates. Exact for an acceleration held over each
    step (the move's, sampled mid-step)."""
    import scipy.linalg

    model = ChainModel(config)
    m, k = linearize(model, variant)
    c = joint_matrix(model.cj)
    n = model.segments
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -np.linalg.solve(m, k)
    a[n:, n:] = -np.linalg.solve(m, c)
    b = np.zeros(2 * n)
    b[n:] = -1.0  # M^-1 (M 1) phi''
    # zero-order hold: [[A, B], [0, 0]] exponentiated gives the step's Ad and Bd at once
    aug = np.zeros((2 * n + 1, 2 * n + 1))
    aug[:2 * n, :2 * n] = a * step
    aug[:2 * n, 2 * n] = b * step
    e = scipy.linalg.expm(aug)
    ad, bd = e[:2 * n, :2 * n], e[:2 * n, 2 * n]
    steps = math.ceil(t_end / step)
    t = np.arange(steps + 1) * step
    _, _, accel = move.sample(t[:-1] + 0.5 * step)
    accel = np.where(t[:-1] + 0.5 * step < move.duration, accel, 0.0)
    x = np.zeros((steps + 1, 2 * n))
    for i in range(steps):
        x[i + 1] = ad @ x[i] + bd * accel[i]
    return t, x[:, :n], x[:, n:]


def cable_state(config: TwinConfig, move: HubMove = DEFAULT_MOVE,
                window_s: float = WINDOW_S) -> CableState:
    """The state of ``config``'s cables for ``move`` (and ``window_s`` after it)."""
    pre = config.cables.pretension
    if config.cables.pairs == 0:
        return CableState("no_cables", "taut", pre, 0.0, 0.0)
    if pre <= 0.0:
        return CableState("one_cable", "one_cable", 0.0, 0.0, 0.0)
    t, beta, _ = hub_response(config, "taut", move, move.duration + window_s)
    model = ChainModel(config)
    # a cable's tension is T0 + stiffness g . beta; the largest drop of any
    drops = np.stack([-stiffness * (beta @ g) for _, stiffness, g, _ in cable_terms(model)])
    during = t <= move.duration
    swing_move = max(float(drops[:, during].max()), 0.0)
    swing_after = max(float(drops[:, ~during].max()), 0.0)
    linear_swing = max(swing_move, swing_after)
    fraction = _buckling_fraction(config)
    if linear_swing < LINEAR_MARGIN * pre and fraction <= BUCKLING_FRACTION:
        return CableState("taut", "taut", pre, swing_move, swing_after, linear_swing, False,
                          fraction)
    # near slack the linear model is not enough: a cable that slackens in the move leaves a
    # residual it does not know; near buckling the chain's second-order shortening adds to the
    # swing (3x the linear one for the paper preset's pair at 20 N). The twin's own chain
    # decides, by its cable tensions.
    res = model.simulate(move, move.duration + window_s, output_rate=1.0 / STEP_S)
    return state_from_tensions(pre, res.t, res.tensions, move.duration, linear_swing,
                               fraction)


def state_from_tensions(pretension: float, t: FloatArray, tensions: FloatArray, end_s: float,
                        linear_swing_n: float = math.nan,
                        buckling_fraction: float = 0.0) -> CableState:
    """The state a run of the chain shows by its cable tensions (nt, cables) at times ``t``,
    the move ending at ``end_s``: what :func:`cable_state` decides by where it runs the chain,
    and what flm sweep reads of each run it makes."""
    if tensions.shape[1] == 0:
        return CableState("no_cables", "taut", pretension, 0.0, 0.0)
    if pretension <= 0.0:
        return CableState("one_cable", "one_cable", 0.0, 0.0, 0.0)
    during = t <= end_s
    swing_move = max(pretension - float(tensions[during].min()), 0.0)
    swing_after = max(pretension - float(tensions[~during].min()), 0.0)
    slack = pretension * (1.0 - SLACK_FRACTION)
    if swing_after >= slack:
        state = "partly_slack"
    elif swing_move >= slack:
        state = "slack_in_move"
    else:
        state = "taut"
    return CableState(state, "taut", pretension, swing_move, swing_after, linear_swing_n, True,
                      buckling_fraction)


def _buckling_fraction(config: TwinConfig) -> float:
    """1 - (f(T0) / f(0+))^2, the taut first mode's with the pretension and without it:
    ~ P / P_critical for the compression P the pretension brings."""
    def lowest(cfg: TwinConfig) -> float:
        model = ChainModel(cfg)
        m, k = linearize(model, "taut")
        return float(generalized_eigh(k, m)[0][0])

    loose = config.with_overrides({"cables.pretension": 0.0})
    return 1.0 - lowest(config) / lowest(loose)
