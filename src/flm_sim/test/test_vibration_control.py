"""The LQG design (flm_sim.design.vibration_control) and its run-time step
(flm_sim.control.lqg_step) against python-control's own answers (dlqr's closed-loop
eigenvalues, the interconnected loop's forced_response) and against the twin's chain."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from flm_common.trajectory import Move345
from flm_sim.control.lqg_step import LqgGains, LqgStep
from flm_sim.design.closed_loop import Disturbance, run_move, settling_time
from flm_sim.design.vibration_control import (
    closed_loop_poles,
    closed_loop_poles_of,
    design_lqg,
    modal_plant,
)
from flm_sim.physics.config import preset

BARE = preset("nominal", {"cables.pairs": 0})


@pytest.fixture(scope="module")
def design():
    return design_lqg(BARE)


def test_the_closed_loop_has_the_poles_the_regulator_and_the_observer_were_designed_for(design):
    """Separation: the interconnection's poles are python-control's dlqr closed-loop
    eigenvalues and the current estimator's, and all lie inside the unit circle."""
    g = design.gains
    q = np.eye(g.states)  # any weights: only K matters here
    _, _, regulator = control.dlqr(g.a, g.b[:, None], q, np.eye(1))
    k_check, _, _ = control.dlqr(g.a, g.b[:, None], q, np.eye(1))
    gains = LqgGains(g.rate_hz, g.a, g.b, g.b_nominal, g.c, np.asarray(k_check)[0], g.m,
                     g.ref_accel, g.ref_jerk)
    poles = closed_loop_poles(gains)
    observer = np.linalg.eigvals(g.a - g.a @ g.m @ g.c)
    expected = np.concatenate([regulator, observer])
    for p in expected:
        assert np.min(np.abs(poles - p)) < 1e-6 * max(1.0, abs(p))
    assert np.abs(design.closed_loop_poles).max() < 1.0


def test_the_step_is_the_loop_python_control_simulates(design):
    """The run-time step closing the loop around the design's own sampled plant gives what
    python-control's forced_response gives for the same interconnection (plant and controller
    as ss systems), driven by the 3-4-5 move's acceleration."""
    g = design.gains
    dt = 1.0 / g.rate_hz
    move = Move345(0.0, math.radians(45.0), 1.0)
    n = int(1.5 / dt)
    t = np.arange(n) * dt
    accel = np.array([move.at(x)[2] for x in t])
    jerk = np.gradient(accel, dt)
    # the runtime loop
    step = LqgStep(g)
    x = np.zeros(g.states)
    tip = np.zeros(n)
    for k in range(n):
        y = g.c @ x
        tip[k] = y[0]
        cmd = step.step(y[0], y[1], y[2], accel[k], jerk[k])
        x = g.a @ x + g.b * cmd.accel + g.b_nominal * accel[k]
    # python-control: the plant with inputs (u, a); the controller as the step computes it,
    # from (tip, mid, hub, a, j) to u, with the prediction as its state
    plant = control.ss(g.a, np.column_stack([g.b, g.b_nominal]), g.c, np.zeros((3, 2)), dt,
                       inputs=["u", "a"], outputs=["tip", "mid", "hub"], name="plant")
    closed = g.a - np.outer(g.b, g.k)
    filt = np.eye(g.states) - g.m @ g.c
    ref = np.column_stack([g.ref_accel, g.ref_jerk])
    feed = np.outer(g.b, g.k)
    ctrl = control.ss(closed @ filt,
                      np.column_stack([closed @ g.m, g.b_nominal + feed @ g.ref_accel,
                                       feed @ g.ref_jerk]),
                      -(g.k @ filt)[None, :],
                      np.concatenate([-(g.k @ g.m), g.k @ ref])[None, :], dt,
                      inputs=["tip", "mid", "hub", "a", "j"], outputs=["u"], name="ctrl")
    # named signals: python-control connects them by name (u, tip, mid, hub; a to both)
    loop = control.interconnect([plant, ctrl], inputs=["a", "j"], outputs=["tip"])
    response = control.forced_response(loop, t, np.vstack([accel, jerk]))
    ref_tip = np.asarray(response.outputs).ravel()
    assert np.max(np.abs(tip - ref_tip)) < 1e-6 * np.max(np.abs(ref_tip))
    assert np.max(np.abs(ref_tip)) > 5e-3  # the move bends the bare link by millimetres


def test_the_reduced_plant_is_the_chain_for_a_small_move():
    """The design's modal plant (first modes, hub acceleration in) against the twin's chain:
    a 1 deg move's tip response, open loop, within 2 % of its peak."""
    plant = modal_plant(BARE)
    move = Move345(0.0, math.radians(1.0), 1.0)
    dt = 1e-3
    t = np.arange(int(2.0 / dt)) * dt
    accel = np.array([move.at(x)[2] for x in t])
    sys = control.ss(plant.a, plant.b_nominal[:, None], plant.c[:1], np.zeros((1, 1)))
    predicted = np.asarray(control.forced_response(sys, t, accel).outputs).ravel()
    chain = run_move(BARE, None, move, after_s=1.0, noise_seed=1)
    on_grid = np.interp(t, chain.t, chain.tip)
    peak = np.abs(predicted).max()
    assert np.max(np.abs(on_grid - predicted)[t < chain.t[-1]]) < 0.02 * peak


def test_the_controller_closes_the_loop_on_the_chain_as_on_its_model(design):
    """The same controller on the twin's chain (run_move: lasers with lag, noise, quantization,
    the hub's stream rules) and on its own linear model: the tip's residual after the move
    agrees within 15 % (the chain is nonlinear at 45 deg and has modes the model leaves out),
    and the chain's settles where the model's does to 0.1 s."""
    g = design.gains
    move = Move345(0.0, math.radians(45.0), 1.0)
    chain = run_move(BARE, g, move, after_s=1.0)
    assert chain.fallback is None and chain.refused == 0
    dt = 1.0 / g.rate_hz
    n = len(chain.t)
    step = LqgStep(g)
    x = np.zeros(g.states)
    tip = np.zeros(n)
    for k, tm in enumerate(chain.t):
        a = move.at(tm)[2]
        y = g.c @ x
        tip[k] = y[0]
        j = (move.at(tm + 1e-4)[2] - move.at(max(0.0, tm - 1e-4))[2]) / 2e-4 \
            if 0 <= tm < 1.0 else 0.0
        cmd = step.step(y[0], y[1], y[2], a, j)
        x = g.a @ x + g.b * cmd.accel + g.b_nominal * a
    after = chain.t >= 1.0
    model_after = np.abs(tip[after]).max()
    assert np.abs(chain.tip[after]).max() == pytest.approx(model_after, rel=0.15)
    assert abs(settling_time(chain.t, chain.tip, 1.0) -
               settling_time(chain.t, tip, 1.0)) < 0.1
    del dt


def test_a_controller_on_another_plant_is_judged_on_that_plant(design):
    """closed_loop_poles_of with the design's own plant is closed_loop_poles; on a much
    softer link (stiffness / 4) the same controller's poles move."""
    own = np.sort_complex(closed_loop_poles_of(design.gains, design.gains))
    assert np.allclose(own, np.sort_complex(design.closed_loop_poles))
    soft = design_lqg(preset("nominal", {"cables.pairs": 0,
                                         "link.youngs_modulus": 50e9})).gains
    other = closed_loop_poles_of(design.gains, soft)
    assert len(other) == len(own)
    assert not np.allclose(np.sort_complex(other), own)


def test_the_gain_file_round_trips_and_refuses_a_wrong_shape(design):
    values = design.gains.as_parameters()
    back = LqgGains.from_parameters(values)
    assert np.array_equal(back.k, design.gains.k) and back.states == design.gains.states
    assert np.array_equal(back.m_without_tip, design.gains.m_without_tip)
    assert back.one_laser
    broken = dict(values, k=values["k"][:-1])
    with pytest.raises(ValueError, match="gain `k` has"):
        LqgGains.from_parameters(broken)
    with pytest.raises(ValueError, match="missing"):
        LqgGains.from_parameters({k: v for k, v in values.items() if k != "m"})
    # a file of before the one-laser observers loads, and can do without neither laser
    older = LqgGains.from_parameters({k: v for k, v in values.items()
                                      if not k.startswith("m_without")})
    assert not older.one_laser
    with pytest.raises(ValueError, match="no observer without the tip laser"):
        LqgStep(older).step(math.nan, 0.0, 0.0, 0.0, 0.0)
    reads_it = np.array(values["m_without_mid"]).reshape(-1, 3)
    reads_it[0, 1] = 1.0
    with pytest.raises(ValueError, match="reads the laser it is for losing"):
        LqgGains.from_parameters(dict(values, m_without_mid=reads_it.ravel().tolist()))


@pytest.mark.parametrize(("lost", "keep"), [(0, [1, 2]), (1, [0, 2])], ids=["tip", "mid"])
def test_each_one_laser_observer_is_python_controls_kalman_gain_without_that_laser(
        design, lost, keep):
    """The observer without a laser is the steady-state Kalman filter of the other laser and
    the hub alone, as python-control's dlqe computes it for those outputs (its predictor gain
    L = A M), and its error dynamics are stable: the modes stay observable from either laser
    with the hub."""
    g = design.gains
    m = g.m_without_tip if lost == 0 else g.m_without_mid
    assert np.all(m[:, lost] == 0.0)
    noise = design.weights.process_noise
    from flm_sim.design.vibration_control import (
        ENCODER_NOISE_RAD,
        LASER_NOISE_M,
        _sampled,
    )

    *_, b_track = _sampled(design.plant, 1.0 / g.rate_hz, design.latency_s, design.lag_samples)
    gn = np.column_stack([g.b_nominal, b_track])
    rn = np.diag([LASER_NOISE_M**2, LASER_NOISE_M**2,
                  max(ENCODER_NOISE_RAD, design.weights.hub_tracking)**2])[np.ix_(keep, keep)]
    predictor, _, _ = control.dlqe(g.a, gn, g.c[keep], np.diag([noise**2, (0.1 * noise)**2]),
                                   rn)
    assert np.allclose(g.a @ m[:, keep], predictor, rtol=1e-6, atol=1e-9)
    error = np.linalg.eigvals(g.a - g.a @ m @ g.c)
    assert np.abs(error).max() < 1.0


@pytest.mark.parametrize("laser", ["tip", "mid"])
def test_a_laser_lost_for_a_second_leaves_the_settling_of_both(design, laser):
    """On the twin's chain (run_move), a laser reading NaN from 0.5 to 1.5 s of the move: the
    control goes on with the other laser's observer, no fallback, and the tip settles within
    twice the time with both lasers (the issue's robustness target); without the one-laser
    observers, the same loss ends the control and the link rings on (the open loop's 16 mm)."""
    move = Move345(0.0, math.radians(45.0), 1.0)
    both = run_move(BARE, design.gains, move, after_s=1.5)
    loss = Disturbance(lost_laser=laser, lost_from_s=0.5, lost_for_s=1.0)
    one = run_move(BARE, design.gains, move, after_s=1.5, disturbance=loss)
    assert one.fallback is None and one.refused == 0
    nominal = settling_time(both.t, both.tip, 1.0)
    assert nominal < 0.5
    assert settling_time(one.t, one.tip, 1.0) < 2.0 * nominal
    import dataclasses

    older = dataclasses.replace(design.gains, m_without_tip=None, m_without_mid=None)
    stopped = run_move(BARE, older, move, after_s=1.5, disturbance=loss)
    assert stopped.fallback is not None and "reads NaN" in stopped.fallback
    assert np.abs(stopped.tip[stopped.t > 2.0]).max() > 10 * np.abs(one.tip[one.t > 2.0]).max()


def test_a_design_from_an_identified_model_closes_the_loop_on_the_twin():
    """flm control design --from-bag's path: the modes flm identify finds in an open-loop
    move (its free decay, ERA) and the model fitted to it, as the plant; the controller
    designed on it then runs on the twin's chain, which it has never seen but through that
    move: stable, and the tip settles within 0.6 s of the move's end (open loop: never)."""
    from flm_sim.design.identification import (
        Record,
        decay_of,
        free_decay_modes,
        modal_model,
    )
    from flm_sim.design.vibration_control import plant_from_identified

    move = Move345(0.0, math.radians(45.0), 1.0)
    opened = run_move(BARE, None, move, after_s=3.0)
    record = Record(opened.t, opened.hub, np.vstack([opened.tip, opened.mid]), 1.0, "twin")
    t, y = decay_of(record)
    model = modal_model(free_decay_modes(t, y), record)
    plant = plant_from_identified(model)
    assert plant.omega[0] / (2 * math.pi) == pytest.approx(2.15, rel=0.02)
    design = design_lqg(BARE, plant=plant)
    assert np.abs(design.closed_loop_poles).max() < 1.0
    closed = run_move(BARE, design.gains, move, after_s=1.5)
    assert closed.fallback is None
    assert settling_time(closed.t, closed.tip, 1.0) < 0.6


def test_flm_control_design_writes_gains_the_node_loads_with_both_one_laser_observers(tmp_path):
    """`flm control design` as a user runs it: the file holds the one-laser observers, the
    node's parameter reader (LqgGains.from_parameters, what configure calls) loads them, and
    the printout gives each observer's convergence."""
    import json
    import shutil
    import subprocess

    import yaml

    out = tmp_path / "gains.yaml"
    done = subprocess.run([shutil.which("flm"), "control", "design", "--pairs", "0", "--out",
                           str(out), "--json"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert set(result["one_laser_observers"]) == {"tip", "mid"}
    assert all(0.9 < z < 1.0 for z in result["one_laser_observers"].values())
    values = yaml.safe_load(out.read_text())["/**/vibration_controller"]["ros__parameters"]
    gains = LqgGains.from_parameters({k.removeprefix("lqg."): v for k, v in values.items()})
    assert gains.one_laser
    text = subprocess.run([shutil.which("flm"), "control", "design", "--pairs", "0", "--out",
                           str(out)], capture_output=True, text=True, timeout=300).stdout
    assert "with a laser lost, the other's and the hub's observer" in text
