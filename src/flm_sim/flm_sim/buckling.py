"""Buckling of the stiffened link: the paper's critical loads (eq. 7-11), the exact fixed-pinned
value, the chain's own buckling load, and the no-compression condition (eq. 6) along a move."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from flm_driver.trajectory import Move345
from flm_sim.chain import ChainModel
from flm_sim.config import TwinConfig
from flm_sim.modes import linearize

#: First root of tan z = z: the fixed-pinned column buckles at (z/l)^2 EI = 20.19 EI / l^2.
FIXED_PINNED_ROOT = float(scipy.optimize.brentq(lambda z: math.tan(z) - z, 4.3, 4.6))
#: Second-pair positions below this fraction of l do not raise the buckling load (eq. 11).
MIN_SECOND_PAIR_FRACTION = 1.0 - 1.0 / math.sqrt(2.0)


@dataclass
class CriticalLoads:
    paper_fixed_pinned_n: float  # eq. 7: 2 pi^2 EI / l^2
    exact_fixed_pinned_n: float  # 20.19 EI / l^2
    chain_pinned_n: float  # the N-segment chain, tip pinned
    chain_with_cables_n: float  # the chain with its cables (taut, pretension included)
    second_pair_x_m: float | None
    segment1_n: float | None  # eq. 8, fixed-pinned over l1 = x2
    segment2_n: float | None  # eq. 8, pinned-pinned over l2 = l - x2
    second_pair_helps: bool | None  # eq. 9: both above the one-pair load
    min_second_pair_x_m: float  # 0.293 l
    max_segment2_length_m: float  # 0.707 l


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


def critical_loads(config: TwinConfig, second_pair_x: float | None = None) -> CriticalLoads:
    link = config.link
    ei, length = link.flexural_rigidity, link.length
    model = ChainModel(config)
    x2 = second_pair_x
    if x2 is None and config.cables.pairs == 2:
        x2 = config.cables.attach_x[1]
    p_cr = 2.0 * math.pi**2 * ei / length**2
    seg1 = seg2 = None
    helps = None
    if x2 is not None:
        if not 0.0 < x2 < length:
            raise ValueError(f"second pair position {x2} m must lie inside the link")
        seg1 = 2.0 * math.pi**2 * ei / x2**2
        seg2 = math.pi**2 * ei / (length - x2) ** 2
        helps = seg1 > p_cr and seg2 > p_cr
    return CriticalLoads(
        paper_fixed_pinned_n=p_cr,
        exact_fixed_pinned_n=FIXED_PINNED_ROOT**2 * ei / length**2,
        chain_pinned_n=chain_buckling_load(model, "pinned"),
        chain_with_cables_n=chain_buckling_load(model, "cables") if config.cables.pairs else
        math.nan,
        second_pair_x_m=x2, segment1_n=seg1, segment2_n=seg2, second_pair_helps=helps,
        min_second_pair_x_m=MIN_SECOND_PAIR_FRACTION * length,
        max_segment2_length_m=length / math.sqrt(2.0))


@dataclass
class CompressionCheck:
    tan_theta: float
    #: eq. 5-6 with the payload alone (the paper's rigid analysis)
    paper_fraction_in_compression: float
    paper_peak_compression_n: float
    #: from the twin: axial force in the outermost segment along the simulated move
    twin_fraction_in_compression: float
    twin_peak_compression_n: float
    critical_load_n: float
    margin: float  # critical load / the larger peak compression


def compression_along_move(config: TwinConfig, move: Move345,
                           samples: int = 2001) -> CompressionCheck:
    """Condition (6), dOmega/dt <= Omega^2 tan(theta), along ``move`` for the tip pair."""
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
    outer = sim.axial_force[:, -1]
    twin_peak = float(max(0.0, -outer.min()))
    critical = critical_loads(config).chain_with_cables_n
    peak = max(paper_peak, twin_peak)
    return CompressionCheck(
        tan_theta=tan_theta,
        paper_fraction_in_compression=float(np.mean(force < 0.0)),
        paper_peak_compression_n=paper_peak,
        twin_fraction_in_compression=float(np.mean(outer < 0.0)),
        twin_peak_compression_n=twin_peak,
        critical_load_n=critical,
        margin=critical / peak if peak > 0.0 else math.inf)
