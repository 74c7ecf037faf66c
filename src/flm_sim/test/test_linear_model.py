"""`flm linearize`: the state-space model about rest against the twin itself (its modes, and the
nonlinear chain's response to a small move), and its files as scipy reads them (MATLAB's .mat
format through scipy.io.loadmat, the other side of the export)."""

import json
import math
import subprocess

import numpy as np
import pytest
import scipy.io
import scipy.signal
from design_grid import GRID, grid_config, grid_id

from flm_common.resources import find_executable
from flm_common.trajectory import Move345
from flm_sim.design.linear_model import LASER_X_M, linear_model
from flm_sim.physics.cable_state import cable_state
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.config import preset
from flm_sim.physics.modes import natural_modes

#: `flm` where its command runs it: the venv's, or the colcon install's (lib/flm_analysis/)
FLM = find_executable("flm_analysis", "flm")

CASES = [("nominal", 0), ("nominal", 1), ("nominal", 2), ("paper", 0), ("paper", 1),
         ("paper", 2)]


@pytest.mark.parametrize(("name", "pairs"), CASES)
def test_the_poles_are_the_twins_modes(name, pairs):
    config = preset(name, {"cables.pairs": pairs})
    lin = linear_model(config)
    modes = natural_modes(config, count=3).frequencies_hz
    assert lin.frequencies_hz()[:3] == pytest.approx(modes, rel=1e-3)
    # the hub's double integrator, and every other pole damped
    poles = lin.poles()
    assert np.sum(np.abs(poles) < 1e-9) == 2
    assert np.all(poles.real < 1e-9)


@pytest.mark.parametrize("case", GRID, ids=grid_id)
def test_a_small_move_is_the_nonlinear_twins_within_1_percent(case):
    """1 deg in 1 s on the design grid: the linear model in its default cable variant (what flm
    linearize writes) driven by the move's hub acceleration through scipy's lsim, against the
    chain itself (geometrically exact, tension-only cables), as flm simulate runs it. With the
    variant the suite used to default to, an unpretensioned pair was 54 % off. Near buckling
    (the paper preset's pair at 20 N: 94 % of the critical load) 1 deg is not small (the
    chain's error grows with the amplitude: 1.5 % at 1 deg, 0.015 % at 0.1 deg); the state
    says so, and there the move is 0.1 deg."""
    config = grid_config(*case)
    near = cable_state(config).near_buckling
    assert near == (case[0] == "paper" and case[1] == 1 and case[3] == 20.0)
    move = Move345(0.0, math.radians(0.1 if near else 1.0), 1.0)
    model = ChainModel(config, sensor_x=list(LASER_X_M))
    twin = model.simulate(move, 2.0, output_rate=1000.0)
    lin = linear_model(config)
    _, _, accel = move.sample(twin.t)
    accel = np.where(twin.t <= move.duration, accel, 0.0)
    system = scipy.signal.StateSpace(lin.a, lin.b, lin.c, lin.d)
    _, y, _ = scipy.signal.lsim(system, accel, twin.t, interp=True)
    for channel in (0, 1):
        nonlinear = twin.sensor_deflection[:, channel]
        peak = np.abs(nonlinear).max()
        assert np.abs(y[:, channel] - nonlinear).max() < 0.01 * peak, (channel, lin.variant)
    assert y[-1, 2] == pytest.approx(move.delta, rel=1e-3)  # the hub angle


def test_the_torque_input_moves_the_whole_link_as_its_rigid_inertia_says():
    """A stiff link under a small constant motor torque: phi = tau t^2 / (2 J) with J the
    motor's, the hub's, the link's (m l^2 / 3 and its segments' own) and the payload's."""
    config = preset("nominal", {"cables.pairs": 0, "link.youngs_modulus": 2e15})
    lin = linear_model(config, "torque")
    t = np.linspace(0.0, 0.2, 201)
    system = scipy.signal.StateSpace(lin.a, lin.b, lin.c, lin.d)
    _, y, _ = scipy.signal.lsim(system, np.full_like(t, 0.01), t)
    link, payload, hub = config.link, config.payload, config.hub
    inertia = (hub.inertia + hub.servo_inertia + link.mass * link.length**2 / 3.0
               + payload.tip_mass * link.length**2)
    assert y[-1, 2] == pytest.approx(0.01 * 0.2**2 / (2.0 * inertia), rel=1e-3)


def test_the_files_hold_the_model_with_its_names(tmp_path):
    lin = linear_model(preset("nominal", {"cables.pairs": 1}), "torque", "one_cable")
    npz, mat = lin.save(tmp_path / "model")
    loaded = scipy.io.loadmat(mat)
    for key, value in (("A", lin.a), ("B", lin.b), ("C", lin.c), ("D", lin.d)):
        assert np.array_equal(loaded[key], value)
        assert np.array_equal(np.load(npz)[key], value)
    assert str(loaded["input_name"][0]) == "motor torque"
    assert [s.strip() for s in loaded["output_names"]][2] == "hub_angle"


def test_flm_linearize_writes_the_model_and_its_bode_plot(tmp_path):
    done = subprocess.run([FLM, "linearize", "--pairs", "1", "--json",
                           "--out", str(tmp_path / "lin")], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["pole_frequencies_hz"] == pytest.approx(out["modes_hz"], rel=1e-3)
    for name in ("model.npz", "model.mat", "bode.png"):
        assert (tmp_path / "lin" / name).stat().st_size > 1000
    bad = subprocess.run([FLM, "linearize", "--input", "force"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
