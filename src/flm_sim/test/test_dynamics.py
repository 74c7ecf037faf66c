import math

import numpy as np
import pytest

from flm_sim.physics.chain import ChainModel, SimulationError
from flm_sim.physics.energy_check import energies, energy_check, energy_drift
from flm_sim.physics.hammer import HOLD, struck
from flm_sim.physics.hub_profile import HubProfile
from flm_sim.physics.linearization import generalized_eigh, linearize
from flm_sim.physics.references import PAPER_MOVE


def test_undamped_free_vibration_conserves_energy(nominal):
    cfg = nominal.with_overrides({"cables.pairs": 0, "damping.ratio": 0.0})
    model = ChainModel(cfg)
    q0 = model.static_deflection(0.05)
    result = model.simulate(HOLD, 10.0, initial=(q0, np.zeros_like(q0)))
    e = energies(model, result)
    assert np.abs(e - e[0]).max() / e[0] < 1e-4


@pytest.mark.parametrize("pairs", [1, 2])
def test_energy_never_rises_as_cables_slacken_and_tighten(nominal, pairs):
    cfg = nominal.with_overrides({"cables.pairs": pairs})
    model = ChainModel(cfg)
    q0 = model.static_deflection(2.0)
    result = model.simulate(HOLD, 1.0, initial=(q0, np.zeros_like(q0)))
    switches = np.sum(np.diff((result.tensions > 0).astype(int), axis=0) != 0)
    assert switches > 20  # the cables really do go slack and taut
    e = energies(model, result)
    assert np.all(np.diff(e) <= 1e-9 * e[0])


@pytest.mark.parametrize("pairs", [0, 1, 2])
def test_undamped_energy_balance_with_0_1_and_2_pairs(nominal, pairs):
    """10 s of undamped free vibration at the default step, where the cables go slack and taut
    hundreds of times (thousands with two pairs): after the paper's move, released from a
    static tip deflection, and after 0.001, 0.002 and 0.01 N s tip impulses: within 1e-5 of
    the energy in each case (the 0.01 N s blow with two pairs was once +2.8e-3, then
    6.7e-5 before the energy projection; each step's correction is a quadrature error, at most
    8e-6 of the energy in one step of that blow, docs/physics.md)."""
    model = ChainModel(nominal.with_overrides({"cables.pairs": pairs, "damping.ratio": 0.0}))
    after_move = model.simulate(PAPER_MOVE, 11.0, output_rate=100.0)
    assert energy_drift(model, after_move, start=101) < 1e-5
    q0 = model.static_deflection(0.5)
    released = model.simulate(HOLD, 10.0, output_rate=100.0, initial=(q0, np.zeros_like(q0)))
    assert energy_drift(model, released) < 1e-5
    # 0.001 N s: with two pairs it gained 4.6e-3 in one step until 2026-12-15 (a Newton solve
    # stopped after one iteration, judged by the contraction of a piece a millionth of a step
    # long: ETA_FLOOR)
    for impulse in (0.001, 0.002):
        hammer = model.simulate(HOLD, 10.0, output_rate=100.0,
                                initial=struck(model, impulse))
        assert energy_drift(model, hammer) < 1e-5, impulse
        assert hammer.stats["energy_defect"] < 2e-6, impulse  # a small correction each step
    # the demo report's table: the blow, with and without the projection
    blow = energy_check(model.config, 0.01)
    assert blow.projected < 1e-5 and blow.largest_correction < 2e-5
    if pairs:
        assert blow.switches > 400 * pairs  # the cables really do go slack and taut
        assert blow.plain > 1e-5  # what the projection is for


def test_the_energy_projection_keeps_the_motion_of_a_finer_step(nominal):
    """The projection scales the link's rates by at most a few 1e-6 a step: the 0.01 N s blow
    with two pairs, 2 s at the default step, is as close to the same blow at an eighth of the
    step (unprojected: its energy within 1e-6) with the projection as without it, at both
    lasers (the mid laser, near the second pair, sees mostly the blow's unresolved modes)."""
    runs = {}
    for project, dt in ((False, None), (True, None), (False, 1.25e-4)):
        model = ChainModel(nominal.with_overrides({
            "cables.pairs": 2, "damping.ratio": 0.0, "solver.energy_projection": project}))
        runs[project, dt] = model.simulate(HOLD, 2.0, initial=struck(model, 0.01), dt=dt)
    fine = runs[False, 1.25e-4].sensor_deflection
    assert energy_drift(model, runs[False, 1.25e-4]) < 1e-6
    plain, projected = (np.abs(runs[p, None].sensor_deflection - fine).max(axis=0)
                        for p in (False, True))
    assert np.all(projected <= 1.1 * plain), (projected, plain)
    assert projected[0] < 0.01 * np.abs(fine[:, 0]).max()


@pytest.mark.parametrize("drive", ["prescribed", "servo"])
def test_with_damping_the_projected_energy_is_what_rk4_has(nominal, drive):
    """The projection's balance counts the work of the joint dampers and, with the servo, of
    its motor (which holds the hub and damps it): a link released from a 0.5 N tip force with
    two pairs and damping loses 17 % (held hub) to 83 % (servo) of its energy in 1 s, and the
    projected energy follows an independent fine-step RK4's (no projection) to 1e-5 of the
    start. A balance that missed a damper (or the motor) would hold the energy above RK4's
    (by 2e-4 of the start: a step whose defect is not a quadrature error is not projected)."""
    model = ChainModel(nominal.with_overrides({"cables.pairs": 2, "hub.drive": drive,
                                               "link.segments": 10}))
    q0 = model.static_deflection(0.5)
    start = (q0, np.zeros_like(q0))
    projected = energies(model, model.simulate(HOLD, 1.0, output_rate=100.0, initial=start))
    fine = energies(model, model.simulate(HOLD, 1.0, output_rate=100.0, initial=start,
                                          integrator="rk4", dt=2e-5))
    assert fine[-1] < 0.9 * fine[0]
    assert np.abs(projected - fine).max() < 1e-5 * fine[0]


@pytest.mark.parametrize("drive", ["prescribed", "servo"])
def test_damped_cables_let_go_where_their_damper_stops_their_pull(nominal, drive):
    """A cable with a damper pulls with k s + c s' while that is positive: slackening, it lets
    go before s = 0. That instant is an event (`cable_events`); until 2026-12-15 only s = 0
    was, and a stage on the damper's kink made the iteration flip the cable between taut and
    slack for ever: 10 N s/m with two pairs "did not converge" (prescribed at 0.917 s, servo
    at 0.609 s), 2 N s/m kept the energy of fine RK4 only to 4.8e-5. Now the link released
    from a 0.5 N tip force follows fine RK4 (tip to 1e-4 of its peak, energy to 5e-5 of the
    start) while the dampers take 68 % (held hub) or 93 % (servo) of its energy in 1 s."""
    model = ChainModel(nominal.with_overrides({"cables.pairs": 2, "cables.damping": 10.0,
                                               "hub.drive": drive, "link.segments": 10}))
    q0 = model.static_deflection(0.5)
    start = (q0, np.zeros_like(q0))
    twin = model.simulate(HOLD, 1.0, initial=start)
    fine = model.simulate(HOLD, 1.0, initial=start, integrator="rk4", dt=1e-5)
    tip = fine.sensor_deflection[:, 0]
    assert np.abs(twin.sensor_deflection[:, 0] - tip).max() < 1e-4 * np.abs(tip).max()
    e_twin, e_fine = energies(model, twin), energies(model, fine)
    assert e_fine[-1] < 0.35 * e_fine[0]
    assert np.abs(e_twin - e_fine).max() < 5e-5 * e_fine[0]
    assert twin.stats["event_splits"] > 100  # the cables do let go and pull again


def test_the_hard_blow_keeps_its_energy_when_the_step_resolves_what_it_excites(nominal):
    """Why the projection is needed: the 0.01 N s blow with two pairs, without the projection,
    walks by 6.7e-5 over 10 s; with its initial velocity kept to the chain's modes under
    300 Hz (the 1 ms step resolves them), it stays within 1e-5 through thousands of switches.
    What the full blow loses is its unresolved modes' (3.8 kHz), not the switching's
    (docs/physics.md)."""
    model = ChainModel(nominal.with_overrides({"cables.pairs": 2, "damping.ratio": 0.0,
                                               "solver.energy_projection": False}))
    q, v = struck(model, 0.01)
    m, k = linearize(model, "taut")
    w2, shapes = generalized_eigh(k, m)
    resolved = np.sqrt(w2) / (2.0 * np.pi) < 300.0
    assert 3 <= resolved.sum() < model.segments
    v[1:] = shapes[:, resolved] @ (shapes[:, resolved].T @ m @ v[1:])  # M-orthonormal shapes
    hammer = model.simulate(HOLD, 10.0, output_rate=100.0, initial=(q, v))
    switches = np.sum(np.diff((hammer.tensions > 0).astype(int), axis=0) != 0)
    assert switches > 1000
    assert energy_drift(model, hammer) < 1e-5


def test_cable_tension_is_never_negative_and_zero_at_rest(nominal):
    model = ChainModel(nominal.with_overrides({"cables.pairs": 2}))
    rest = model.simulate(HOLD, 0.5)
    assert np.all(rest.tensions == 0.0)
    moving = model.simulate(PAPER_MOVE, 1.5)
    assert moving.tensions.min() >= 0.0
    assert moving.tensions.max() > 1.0


def test_pretension_at_rest(nominal):
    model = ChainModel(nominal.with_overrides({"cables.pretension": 5.0}))
    rest = model.simulate(HOLD, 0.2)
    assert rest.tensions == pytest.approx(np.full_like(rest.tensions, 5.0), rel=1e-9)


def test_prescribed_hub_follows_the_trajectory(nominal):
    result = ChainModel(nominal).simulate(PAPER_MOVE, 1.5)
    pos, rate, _ = PAPER_MOVE.sample(result.t)
    assert np.abs(result.hub_angle - pos).max() < 1e-12
    assert np.abs(result.hub_rate - rate).max() < 1e-12
    assert result.hub_angle[-1] == pytest.approx(math.pi / 4.0)


def test_servo_hub_tracks_within_a_tenth_of_a_degree(nominal):
    cfg = nominal.with_overrides({"hub.drive": "servo"})
    result = ChainModel(cfg).simulate(PAPER_MOVE, 1.5)
    pos, _, _ = PAPER_MOVE.sample(result.t)
    error = np.abs(result.hub_angle - pos)
    assert error.max() < math.radians(0.1)
    assert error.max() > 0.0  # a servo does lag


@pytest.mark.parametrize("pairs", [0, 1, 2])
def test_implicit_scheme_agrees_with_fine_rk4(nominal, pairs):
    cfg = nominal.with_overrides({"cables.pairs": pairs, "link.segments": 10})
    model = ChainModel(cfg)
    fast = model.simulate(PAPER_MOVE, 1.5)
    fine = model.simulate(PAPER_MOVE, 1.5, integrator="rk4", dt=2e-5)
    for c in range(2):
        peak = np.abs(fine.sensor_deflection[:, c]).max()
        err = np.abs(fast.sensor_deflection[:, c] - fine.sensor_deflection[:, c]).max()
        assert err / peak < 5e-4, (c, err / peak)


def test_gauss4_converges_at_least_at_second_order(nominal):
    # fourth order on smooth problems; the stiff, unresolved chain modes cost some of that
    # (order reduction of Gauss methods on stiff problems), never below second order
    # a tight Newton tolerance, so that what is measured is the discretization error
    cfg = nominal.with_overrides({"cables.pairs": 0, "link.segments": 10,
                                  "solver.tolerance": 1e-14})
    model = ChainModel(cfg)
    ref = model.simulate(PAPER_MOVE, 1.5, output_rate=100.0, dt=1e-4)
    errs = [np.abs(model.simulate(PAPER_MOVE, 1.5, output_rate=100.0, dt=dt)
                   .sensor_deflection[:, 0] - ref.sensor_deflection[:, 0]).max()
            for dt in (8e-3, 4e-3, 2e-3, 1e-3)]
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all(ratios > 4.0), ratios
    assert errs[-1] < 1e-8 * 0.023


def test_the_papers_move_matches_the_reference_figures(nominal):
    """docs/sources.md, section 7: nominal steel, N = 20, T0 = 0, 45 deg / 1 s move."""
    bare = ChainModel(nominal.with_overrides({"cables.pairs": 0})).simulate(PAPER_MOVE, 2.0)
    during, after = bare.t <= 1.0, bare.t > 1.0
    assert np.abs(bare.sensor_deflection[during, 0]).max() == pytest.approx(0.023, rel=0.05)
    assert np.abs(bare.sensor_deflection[after, 0]).max() == pytest.approx(0.016, rel=0.05)
    one = ChainModel(nominal, sensor_x=[0.5, 0.25]).simulate(PAPER_MOVE, 1.0)
    assert np.abs(one.sensor_deflection[:, 0]).max() == pytest.approx(0.14e-3, rel=0.05)
    assert np.abs(one.sensor_deflection[:, 1]).max() == pytest.approx(0.15e-3, rel=0.05)
    assert one.tensions.max() == pytest.approx(3.9, rel=0.05)


def test_link_lags_the_hub_and_deflection_curve_starts_at_the_clamp(nominal):
    result = ChainModel(nominal.with_overrides({"cables.pairs": 0})).simulate(PAPER_MOVE, 0.3)
    assert result.sensor_deflection[-1, 0] < 0.0  # accelerating in +: deflection < 0
    assert np.all(result.joints[:, 0, :] == 0.0)
    assert result.joints[-1, -1, 0] < 0.5  # foreshortening: the tip's x shrinks


def test_axial_force_is_tension_when_spinning_steadily(nominal):
    cfg = nominal.with_overrides({"cables.pairs": 0, "damping.ratio": 0.0})
    model = ChainModel(cfg)
    omega = 2.0
    profile = HubProfile(np.zeros(1), np.array([[0.0, omega, 0.0, 0.0, 0.0, 0.0]]))
    q, v = model.rest_state()
    v[0] = omega
    result = model.simulate(profile, 0.05, initial=(q, v))
    # the hub joint carries the centripetal force of everything outboard
    expected = omega**2 * (0.1755 * 0.25 + 0.18 * 0.5)
    assert result.axial_force[-1, 0] == pytest.approx(expected, rel=1e-3)
    assert np.all(result.axial_force[-1] > 0.0)


def test_hub_torque_is_the_rigid_body_torque_without_flex(nominal):
    # a very stiff, heavily damped link moves as a rigid body: torque = J_total * accel
    stiff = nominal.with_overrides({"cables.pairs": 0, "link.youngs_modulus": 2e14,
                                    "link.segments": 4, "damping.mode": "joint",
                                    "damping.joint_coefficient": 20.0})
    result = ChainModel(stiff).simulate(PAPER_MOVE, 1.0)
    inertia = 1e-4 + 0.1755 * 0.5**2 / 3.0 + 0.18 * 0.5**2
    for i in (100, 200, 800, 900):
        assert result.hub_torque[i] == pytest.approx(inertia * result.hub_accel[i], rel=2e-3)


def test_a_failing_integration_says_where(nominal):
    cfg = nominal.with_overrides({"solver.max_iterations": 2, "solver.tolerance": 1e-30})
    with pytest.raises(SimulationError, match="did not converge at t = "):
        ChainModel(cfg).simulate(PAPER_MOVE, 0.1)


def test_joint_positions_are_the_outputs_deflection_curve(nominal):
    model = ChainModel(nominal)
    result = model.simulate(PAPER_MOVE, 0.5)
    assert np.allclose(model.joint_positions(result.q), result.joints, rtol=0, atol=1e-15)


def decay_ratio(config, t_end):
    """The damping ratio of the free vibration after a tip force is released, from the
    logarithmic decrement of the tip's peaks (the time domain: what a bag's residual shows)."""
    import scipy.signal

    model = ChainModel(config)
    q = model.static_deflection(0.5)
    result = model.simulate(HOLD, t_end, output_rate=2000.0, initial=(q, np.zeros_like(q)))
    tip = result.sensor_deflection[:, 0]
    peaks, _ = scipy.signal.find_peaks(tip)
    slope = np.polyfit(result.t[peaks], np.log(tip[peaks]), 1)[0]
    frequency = 1.0 / np.mean(np.diff(result.t[peaks]))
    return -slope / (2.0 * math.pi * frequency)


def test_the_links_damping_does_not_depend_on_the_mesh(nominal):
    """damping.ratio is the link's: N = 10, 20, 40 and 80 decay alike, within 5 % (the paper's
    per-joint 0.01 N m s/rad gave a first-mode ratio that halved each time N doubled)."""
    ratios = [decay_ratio(nominal.with_overrides({"cables.pairs": 0, "link.segments": n,
                                                  "damping.ratio": 0.01}), 2.0)
              for n in (10, 20, 40, 80)]
    assert max(ratios) / min(ratios) - 1.0 < 0.05, ratios
    assert ratios[1] == pytest.approx(0.01, rel=0.01)
    joint = [decay_ratio(nominal.with_overrides({"cables.pairs": 0, "link.segments": n,
                                                 "damping.mode": "joint"}), 2.0)
             for n in (10, 20)]
    assert joint[0] / joint[1] == pytest.approx(2.0, rel=0.1)
    # with a pretensioned pair too (both cables taut: a linear system to measure)
    taut = [decay_ratio(nominal.with_overrides({"cables.pretension": 20.0, "link.segments": n,
                                                "damping.ratio": 0.01}), 1.0)
            for n in (10, 40)]
    assert max(taut) / min(taut) - 1.0 < 0.05, taut


@pytest.mark.parametrize("pairs", [1, 2])
def test_a_run_does_not_depend_on_the_hour_it_starts(nominal, pairs):
    """The live twin runs for hours: the same state held still from t = 0 and from t = 10^4 s
    (step 10^7) must move the same, to the bit. A whole step is dt itself: it once was
    t_end - t, a few ulps off dt depending on t, which chose the step's linear solver."""
    model = ChainModel(nominal.with_overrides({"cables.pairs": pairs}))
    profile = HubProfile.from_moves([(0.0, HOLD)])
    q0 = model.static_deflection(1.0)
    dt = model.config.solver.dt
    runs = [model.advance(profile, q0, np.zeros_like(q0), first, 400, dt)[:2]
            for first in (0, 10**7)]
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
