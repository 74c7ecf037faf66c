"""Buckling of the stiffened link: the paper's critical loads (eq. 7-11), the exact fixed-pinned
value, the chain's own buckling load, and the no-compression condition (eq. 6) along a move."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from flm_common.arrays import FloatArray
from flm_common.trajectory import Move345
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.config import TwinConfig
from flm_sim.physics.linearization import linearize

__all__ = ["BOUNDARY_TOLERANCE", "FIXED_PINNED_ROOT", "MIN_MARGIN", "MIN_SECOND_PAIR_FRACTION",
           "CompressionCheck",
           "CriticalLoads", "TotalMargin", "chain_buckling_load", "compression_along_move",
           "critical_loads", "rest_buckling_fraction", "second_pair_lines",
           "total_compression_margin", "with_second_pair"]

#: First root of tan z = z: the fixed-pinned column buckles at (z/l)^2 EI = 20.19 EI / l^2.
FIXED_PINNED_ROOT = float(scipy.optimize.brentq(lambda z: math.tan(z) - z, 4.3, 4.6))
#: Second-pair positions below this fraction of l do not raise the buckling load (eq. 11).
MIN_SECOND_PAIR_FRACTION = 1.0 - 1.0 / math.sqrt(2.0)
#: a segment's eq. 8 load within this fraction of one pair's is "at the boundary" x2 = 0.293 l,
#: where the paper's rule makes no claim (at exactly 0.293 l the two are equal, and a strict
#: comparison was decided by the last bit of the arithmetic)
BOUNDARY_TOLERANCE = 1e-6


@dataclass
class CriticalLoads:
    """Critical tip loads [N]. The chain's with its cables are incremental: on top of the
    compression its pretension already puts into the link (see :class:`CompressionCheck` for
    the total)."""

    paper_fixed_pinned_n: float  # eq. 7: 2 pi^2 EI / l^2
    exact_fixed_pinned_n: float  # 20.19 EI / l^2
    chain_pinned_n: float  # the N-segment chain, tip pinned
    chain_with_cables_n: float  # the chain with its cables (taut, pretension included)
    second_pair_x_m: float | None
    #: the chain with the first (tip) pair only: what a second pair is measured against
    chain_one_pair_n: float | None
    segment1_n: float | None  # eq. 8, fixed-pinned over l1 = x2
    segment2_n: float | None  # eq. 8, pinned-pinned over l2 = l - x2
    #: the paper's claim (eq. 9): the second pair helps only if both segments beat one pair
    #: (None: no second pair, or at the boundary, where it claims neither)
    second_pair_helps: bool | None
    #: the chain's answer: its buckling load with the second pair above that with one pair
    chain_second_pair_raises: bool | None
    min_second_pair_x_m: float  # 0.293 l
    max_segment2_length_m: float  # 0.707 l
    #: the second pair within BOUNDARY_TOLERANCE of 0.293 l: the paper's rule is silent there
    at_boundary: bool = False

    @property
    def paper_rule_holds(self) -> bool | None:
        """Whether the paper's eq. 9 verdict is the chain's."""
        if self.second_pair_helps is None or self.chain_second_pair_raises is None:
            return None
        return self.second_pair_helps == self.chain_second_pair_raises


def chain_buckling_load(model: ChainModel, tip: str = "cables") -> float:
    """Smallest compressive dead load [N] along the link axis at the tip that makes the chain's
    stiffness singular. ``tip="pinned"`` removes the cables and pins the tip laterally."""
    if tip == "pinned":
        bare = ChainModel(model.config.with_overrides({"cables.pairs": 0}))
        _, k = linearize(bare)
        # the tip's lateral constraint sum_i L beta_i = 0, eliminated with a null-space basis
        z = scipy.linalg.null_space(np.full((1, model.segments), model.seg_len))
        k = z.T @ k @ z
        g = model.seg_len * (z.T @ z)
    elif tip == "cables":
        _, k = linearize(model, "taut")
        g = model.seg_len * np.eye(model.segments)
    else:
        raise ValueError(f"tip must be 'cables' or 'pinned', got {tip!r}")
    # a compressive tip load P adds -P L to each diagonal entry: V = P sum_i L cos(beta_i)
    return float(scipy.linalg.eigh(k, g, eigvals_only=True, subset_by_index=[0, 0])[0])


def with_second_pair(config: TwinConfig, x2: float) -> TwinConfig:
    """``config`` with two pairs, the second at ``x2`` [m] (the first where it was)."""
    if not 0.0 < x2 < config.link.length:
        raise ValueError(f"second pair position {x2} m must lie inside the link "
                         f"(0, {config.link.length})")
    return config.with_overrides({"cables.pairs": 2,
                                  "cables.attach_x": [config.cables.attach_x[0], x2]})


def critical_loads(config: TwinConfig, second_pair_x: float | None = None) -> CriticalLoads:
    """The paper's and the chain's critical loads; with ``second_pair_x`` [m] the chain has
    its second pair there (two pairs whatever ``config`` had)."""
    link = config.link
    ei, length = link.flexural_rigidity, link.length
    x2 = second_pair_x
    if x2 is None and config.cables.pairs == 2:
        x2 = config.cables.attach_x[1]
    if x2 is not None:
        config = with_second_pair(config, x2)
    model = ChainModel(config)
    p_cr = 2.0 * math.pi**2 * ei / length**2
    seg1 = seg2 = one_pair = None
    helps = raises = None
    at_boundary = False
    with_cables = chain_buckling_load(model, "cables") if config.cables.pairs else math.nan
    if x2 is not None:
        seg1 = 2.0 * math.pi**2 * ei / x2**2
        seg2 = math.pi**2 * ei / (length - x2) ** 2
        weakest = min(seg1, seg2)
        at_boundary = abs(weakest - p_cr) <= BOUNDARY_TOLERANCE * p_cr
        helps = None if at_boundary else weakest > p_cr
        one_pair = chain_buckling_load(ChainModel(config.with_overrides({"cables.pairs": 1})),
                                       "cables")
        raises = with_cables > one_pair
    return CriticalLoads(
        paper_fixed_pinned_n=p_cr,
        exact_fixed_pinned_n=FIXED_PINNED_ROOT**2 * ei / length**2,
        chain_pinned_n=chain_buckling_load(model, "pinned"),
        chain_with_cables_n=with_cables,
        second_pair_x_m=x2, chain_one_pair_n=one_pair, segment1_n=seg1, segment2_n=seg2,
        second_pair_helps=helps, chain_second_pair_raises=raises,
        min_second_pair_x_m=MIN_SECOND_PAIR_FRACTION * length,
        max_segment2_length_m=length / math.sqrt(2.0), at_boundary=at_boundary)


def second_pair_lines(loads: CriticalLoads) -> list[str]:
    """The paper's 0.293 l rule as the paper's claim, the chain's figures beside it, and a
    one-line verdict (for `flm buckling` and the demo report)."""
    lines = [f"  the paper's rule (eq. 9-11): a second pair raises the buckling load only beyond "
             f"x = {loads.min_second_pair_x_m:.4f} m (0.293 l; segment 2 shorter than "
             f"{loads.max_segment2_length_m:.4f} m = 0.707 l)"]
    if loads.second_pair_x_m is None:
        return lines
    if loads.at_boundary:
        claim = "is at the boundary of its rule (no claim either way)"
    else:
        claim = "says it " + ("raises" if loads.second_pair_helps else "does not raise") + " it"
    lines.append(f"    at x = {loads.second_pair_x_m:.3f} m the paper {claim}: eq. 8 "
                 f"segment 1 {loads.segment1_n:.1f} N, segment 2 {loads.segment2_n:.1f} N "
                 f"against {loads.paper_fixed_pinned_n:.1f} N")
    assert loads.chain_one_pair_n is not None  # set whenever second_pair_x_m is
    change = 100.0 * (loads.chain_with_cables_n / loads.chain_one_pair_n - 1.0)
    lines.append(f"    the chain: one pair {loads.chain_one_pair_n:.1f} N, with the second pair "
                 f"{loads.chain_with_cables_n:.1f} N ({change:+.0f} %)")
    if loads.at_boundary:
        lines.append("    verdict: at the boundary: the paper's rule makes no claim to check here")
    elif loads.paper_rule_holds:
        lines.append("    verdict: the chain agrees with the paper here")
    else:
        lines.append("    verdict: the paper's rule does not hold here: an added lateral support "
                     "raises the chain's buckling load wherever it is")
    return lines


def rest_buckling_fraction(config: TwinConfig) -> float:
    """The fraction of its buckling load the link is under at rest: the pretension's
    compression where it is largest (inboard of every pair: 2 T0 cos(theta) each) over that
    plus the chain's incremental buckling load."""
    cables = config.cables
    if cables.pairs == 0 or cables.pretension == 0.0:
        return 0.0
    rest = sum(2.0 * cables.pretension * x / math.hypot(x, cables.anchor_offset)
               for x in cables.attach_x[:cables.pairs])
    incremental = chain_buckling_load(ChainModel(config), "cables")
    return float(rest / (rest + incremental))


#: a margin below this is too close to buckling
MIN_MARGIN = 2.0


@dataclass
class CompressionCheck:
    """The link's axial compression along a move against its buckling load, like with like:
    totals (the pretension's compression at rest plus the move's), in every segment [N]."""

    tan_theta: float
    #: eq. 5-6 with the payload alone (the paper's rigid analysis): the move's compression
    paper_fraction_in_compression: float
    paper_peak_compression_n: float
    #: the twin: the fraction of the move with some segment in compression (total)
    twin_fraction_in_compression: float
    #: the twin: the most the move adds to a segment's compression at rest
    twin_peak_compression_n: float
    rest_compression_n: float  # the pretension's, at rest, in the most compressed segment
    peak_total_compression_n: float  # rest + move, the most over segments and the move
    critical_load_n: float  # incremental (chain_with_cables_n)
    critical_total_n: float  # rest compression + incremental, in the critical segment
    margin: float  # min over segments of the total critical over the peak total compression
    #: the share of the peak total compression that is the pretension's at rest
    pretension_share: float

    @property
    def verdict(self) -> str:
        """The margin's verdict in words."""
        if self.margin >= MIN_MARGIN:
            return "OK"
        if self.pretension_share >= 0.5:
            return (f"TOO CLOSE: the pretension puts {100 * self.pretension_share:.0f} % of the "
                    "peak compression into the link at rest; lower cables.pretension (slowing "
                    "the move cannot help)")
        return "TOO CLOSE: slow the move down"


def compression_along_move(config: TwinConfig, move: Move345,
                           samples: int = 2001) -> CompressionCheck:
    """Condition (6), dOmega/dt <= Omega^2 tan(theta), along ``move`` for the tip pair, and
    the margin to buckling of every segment's total compression along the simulated move."""
    if config.cables.pairs == 0:
        raise ValueError("the compression check needs at least one cable pair")
    cables, link = config.cables, config.link
    x = cables.attach_x[0]
    tan_theta = cables.anchor_offset / x
    t = np.linspace(0.0, move.duration, samples)
    _, omega, alpha = move.sample(t)
    mass = config.payload.tip_mass
    # the pair's loaded cable balances the Euler force; its axial part pushes on the link
    force = mass * omega**2 * link.length - mass * np.abs(alpha) * link.length / tan_theta
    paper_peak = float(max(0.0, -force.min()))
    sim = ChainModel(config).simulate(move, move.duration, output_rate=1000.0)
    compression = -sim.axial_force  # (nt, N), > 0 compressive
    rest = compression[0]  # at rest: the pretension's
    added = compression - rest
    critical = critical_loads(config).chain_with_cables_n
    m = total_compression_margin(compression, critical)
    return CompressionCheck(
        tan_theta=tan_theta,
        paper_fraction_in_compression=float(np.mean(force < 0.0)),
        paper_peak_compression_n=paper_peak,
        twin_fraction_in_compression=float(np.mean((compression > 0.0).any(axis=1))),
        twin_peak_compression_n=float(max(0.0, added.max())),
        rest_compression_n=float(max(0.0, rest.max())),
        peak_total_compression_n=m.peak_total_n,
        critical_load_n=critical,
        critical_total_n=m.critical_total_n,
        margin=m.margin,
        pretension_share=m.pretension_share)


@dataclass
class TotalMargin:
    """The link's total compression against its critical load: the margin and its parts."""

    margin: float  # min over segments of the total critical over the peak total compression
    critical_total_n: float  # in the worst segment
    peak_total_n: float  # the most over segments and time
    pretension_share: float  # of the peak total compression, the pretension's at rest


def total_compression_margin(compression: FloatArray, critical_n: float) -> TotalMargin:
    """Like with like, per segment: the total critical load (the compression at rest, the
    first sample, plus the chain's incremental critical tip load ``critical_n``, which adds to
    every segment) over the peak total compression along the run; ``compression`` is (nt, N),
    > 0 compressive. inf when no segment is ever in compression."""
    rest = compression[0]
    # per segment, the twin's total (the paper's rigid analysis has no pretension: its
    # compression is not one to add to the pretension's)
    peak_total = compression.max(axis=0)
    critical_total = rest + critical_n
    ratios = np.full(peak_total.shape, math.inf)
    loaded = peak_total > 0.0
    ratios[loaded] = critical_total[loaded] / peak_total[loaded]
    worst = int(np.argmin(ratios))
    top = int(np.argmax(peak_total))
    return TotalMargin(
        margin=float(ratios[worst]), critical_total_n=float(critical_total[worst]),
        peak_total_n=float(max(0.0, peak_total.max())),
        pretension_share=float(max(0.0, rest[top]) / peak_total[top]) if peak_total[top] > 0
        else 0.0)
