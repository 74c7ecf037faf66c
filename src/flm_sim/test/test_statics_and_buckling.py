import math

import beam_fe  # the outside reference: a beam FE model written apart from flm
import pytest

from flm_sim.physics.buckling import (
    FIXED_PINNED_ROOT,
    MIN_SECOND_PAIR_FRACTION,
    chain_buckling_load,
    compression_along_move,
    critical_loads,
    second_pair_lines,
)
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.references import PAPER_MOVE


def fe_args(config):
    link, cables = config.link, config.cables
    return dict(length=link.length, ei=link.flexural_rigidity,
                attach_x=cables.attach_x[:cables.pairs], anchor=cables.anchor_offset,
                cable_ea=cables.youngs_modulus * cables.area)


@pytest.mark.parametrize("segments", [10, 20, 40])
def test_static_tip_deflection_matches_pl3_over_3ei(nominal, segments):
    cfg = nominal.with_overrides({"cables.pairs": 0, "link.segments": segments})
    model = ChainModel(cfg)
    load = 0.02
    q = model.static_deflection(load)
    expected = load * 0.5**3 / (3.0 * cfg.link.flexural_rigidity)
    assert model.lateral(q, 0.5) == pytest.approx(expected, rel=0.6 / segments**2 * 100)


def test_static_error_falls_as_one_over_n_squared(nominal):
    errors = []
    for n in (10, 20, 40):
        model = ChainModel(nominal.with_overrides({"cables.pairs": 0, "link.segments": n}))
        exact = 0.02 * 0.5**3 / (3.0 * 1.6875)
        errors.append(model.lateral(model.static_deflection(0.02), 0.5) / exact - 1.0)
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.1)
    assert errors[1] / errors[2] == pytest.approx(4.0, rel=0.1)


def test_exact_fixed_pinned_constant():
    assert pytest.approx(20.19, abs=0.01) == FIXED_PINNED_ROOT**2


def test_chain_buckling_load_converges_to_the_exact_fixed_pinned_value(nominal):
    exact = 20.19 * 1.6875 / 0.25
    loads = [chain_buckling_load(ChainModel(nominal.with_overrides({"link.segments": n})),
                                 "pinned") for n in (20, 40, 80)]
    assert loads[-1] == pytest.approx(exact, rel=1e-3)
    assert loads[0] < loads[1] < loads[2] < exact * 1.0005


def test_paper_thresholds_and_the_papers_second_pair_claim(nominal):
    two = nominal.with_overrides({"cables.pairs": 2})
    loads = critical_loads(two)
    assert loads.paper_fixed_pinned_n == pytest.approx(2 * math.pi**2 * 1.6875 / 0.25)
    assert loads.min_second_pair_x_m == pytest.approx(0.293 * 0.5, abs=1e-3)
    assert loads.max_segment2_length_m == pytest.approx(0.707 * 0.5, abs=1e-3)
    assert loads.second_pair_helps is True and loads.paper_rule_holds is True
    near = critical_loads(two, second_pair_x=0.12)
    # the paper's eq. 9 says no; the chain, as any added lateral support, says yes
    assert near.second_pair_helps is False and near.chain_second_pair_raises is True
    assert near.paper_rule_holds is False
    assert loads.chain_with_cables_n > 2.5 * loads.chain_pinned_n


@pytest.mark.parametrize(("x2", "beam_n"), [(0.05, 158.0), (0.1, 188.0), (0.3, 397.0)])
def test_the_second_pair_moves_in_the_chain_and_its_buckling_load_is_the_beams(nominal, x2,
                                                                             beam_n):
    """--second-pair-x moves the pair in the model: the chain's load follows the beam FE's
    (the issue's 158 / 188 / 397 N), all above one pair's 136 N."""
    loads = critical_loads(nominal, second_pair_x=x2)  # one pair configured: two in the model
    moved = nominal.with_overrides({"cables.pairs": 2, "cables.attach_x": [0.5, x2]})
    beam = beam_fe.buckling_load(**fe_args(moved))
    assert beam == pytest.approx(beam_n, abs=1.0)
    assert loads.chain_with_cables_n == pytest.approx(beam, rel=0.025)  # N = 20
    fine = critical_loads(moved.with_overrides({"link.segments": 40}))
    assert fine.chain_with_cables_n == pytest.approx(beam, rel=0.006)
    one = beam_fe.buckling_load(**fe_args(nominal))
    assert loads.chain_one_pair_n == pytest.approx(one, rel=0.01) and one < beam


@pytest.mark.parametrize("pretension", [0.0, 5.0])
@pytest.mark.parametrize("pairs", [0, 1, 2])
def test_static_deflection_is_the_beams_with_slack_and_taut_cables(nominal, pairs, pretension):
    """A 0.5 N tip force against the beam FE: without pretension one cable of each pair goes
    taut, the other slack (it gave -0.75 mm for +0.13 mm once); with it both stay taut."""
    config = nominal.with_overrides({"cables.pairs": pairs, "cables.pretension": pretension,
                                     "link.segments": 40})
    model = ChainModel(config)
    beam = beam_fe.tip_deflection(**fe_args(config), pretension=pretension, force=0.5)
    for force in (0.5, -0.5):
        tip = model.lateral(model.static_deflection(force), 0.5)
        assert tip == pytest.approx(math.copysign(beam, force), rel=0.006)
    if pairs == 1 and pretension == 0.0:
        assert beam == pytest.approx(0.13e-3, rel=0.01)


def test_pretension_uses_up_buckling_margin(nominal):
    free = critical_loads(nominal).chain_with_cables_n
    pre = critical_loads(nominal.with_overrides({"cables.pretension": 10.0})).chain_with_cables_n
    # each taut cable pushes T0 cos(theta) into the link: about 2 * 10 N of the margin
    assert free - pre == pytest.approx(2 * 10.0 * 0.5 / math.hypot(0.5, 0.07), rel=0.05)


def test_no_compression_condition_along_the_papers_move(nominal):
    check = compression_along_move(nominal, PAPER_MOVE)
    assert check.tan_theta == pytest.approx(0.14)
    # model.md: eq. (6) holds only ~2.6 % of the move; a few newtons against ~136 N
    assert 1.0 - check.paper_fraction_in_compression == pytest.approx(0.026, abs=0.005)
    assert 1.0 < check.paper_peak_compression_n < 6.0
    assert check.twin_fraction_in_compression > 0.9
    assert 1.0 < check.twin_peak_compression_n < 6.0
    assert check.rest_compression_n == 0.0  # no pretension
    assert check.margin > 20.0 and check.verdict == "OK"


def test_the_margin_compares_totals_and_names_the_pretension(nominal):
    """The paper preset: 11 N of incremental buckling load on top of the pretension's 30.3 N,
    against a peak total compression the move hardly raises: 41.3 / 30.3 = 1.36, not
    11 / 30.3; and the verdict is to lower the pretension, not to slow the move."""
    from flm_sim.physics.config import preset

    check = compression_along_move(preset("paper"), PAPER_MOVE)
    assert check.rest_compression_n == pytest.approx(2 * 15.304 * 0.5 / math.hypot(0.5, 0.07),
                                                     rel=0.01)
    assert check.critical_total_n == pytest.approx(check.rest_compression_n
                                                   + check.critical_load_n)
    assert check.margin == pytest.approx(1.37, abs=0.02)
    assert check.pretension_share > 0.9
    assert "lower cables.pretension" in check.verdict and "slow" not in check.verdict.split(
        "(")[0]
    # a fast move on a slack pair: the move's own compression, and slowing down is the cure
    fast = compression_along_move(nominal.with_overrides({"payload.mass": 0.5}),
                                  PAPER_MOVE.__class__(0.0, math.radians(90.0), 0.5))
    assert fast.pretension_share == 0.0
    assert fast.margin < 2.0 and fast.verdict == "TOO CLOSE: slow the move down"


def test_the_margin_looks_at_every_segment(nominal):
    """Two pairs: the segments inboard of the second pair carry both pairs' compression."""
    two = nominal.with_overrides({"cables.pairs": 2, "cables.pretension": 5.0})
    check = compression_along_move(two, PAPER_MOVE)
    one_pair_rest = 2 * 5.0 * 0.5 / math.hypot(0.5, 0.07)
    both = one_pair_rest + 2 * 5.0 * 0.3 / math.hypot(0.3, 0.07)
    assert check.rest_compression_n == pytest.approx(both, rel=0.01)


def test_at_exactly_0_293_l_the_verdict_is_at_the_boundary_not_a_tie_broken_by_rounding(
        nominal):
    """Eq. 8's segment 2 load equals one pair's at x2 = (1 - 1/sqrt 2) l exactly: neither
    side of the paper's rule, whatever the last bit of the arithmetic says."""
    length = nominal.link.length
    for x2 in (MIN_SECOND_PAIR_FRACTION * length * (1 + 1e-12),
               MIN_SECOND_PAIR_FRACTION * length,
               MIN_SECOND_PAIR_FRACTION * length * (1 - 1e-12)):
        loads = critical_loads(nominal.with_overrides({"cables.pairs": 2}), x2)
        assert loads.at_boundary and loads.second_pair_helps is None
        assert loads.paper_rule_holds is None
        assert "at the boundary" in second_pair_lines(loads)[-1]
    off = critical_loads(nominal.with_overrides({"cables.pairs": 2}),
                         MIN_SECOND_PAIR_FRACTION * length * 1.01)
    assert not off.at_boundary and off.second_pair_helps is True
