import math

import pytest

from flm_sim.buckling import (
    FIXED_PINNED_ROOT,
    chain_buckling_load,
    compression_along_move,
    critical_loads,
)
from flm_sim.chain import ChainModel
from flm_sim.references import PAPER_MOVE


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


def test_paper_thresholds_and_second_pair_check(nominal):
    two = nominal.with_overrides({"cables.pairs": 2})
    loads = critical_loads(two)
    assert loads.paper_fixed_pinned_n == pytest.approx(2 * math.pi**2 * 1.6875 / 0.25)
    assert loads.min_second_pair_x_m == pytest.approx(0.293 * 0.5, abs=1e-3)
    assert loads.max_segment2_length_m == pytest.approx(0.707 * 0.5, abs=1e-3)
    assert loads.second_pair_helps is True
    assert critical_loads(two, second_pair_x=0.12).second_pair_helps is False
    assert loads.chain_with_cables_n > 2.5 * loads.chain_pinned_n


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
    assert check.margin > 20.0
