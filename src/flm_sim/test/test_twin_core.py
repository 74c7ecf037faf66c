import math

import numpy as np
import pytest

from flm_common.move_validation import MoveRejected
from flm_sim.physics.config import ConfigError, preset
from flm_sim.physics.laser_model import LaserModel
from flm_sim.twin.core import TwinEngine, TwinSettings
from flm_sim.twin.parameters import PARAMETERS, check, twin_config, twin_settings


def run(engine, steps, chunk=50):
    chunks = []
    while steps > 0:
        n = min(chunk, steps)
        chunks.append(engine.advance(n))
        steps -= n
    return chunks


def armed(engine: TwinEngine) -> TwinEngine:
    engine.enable(True)
    return engine


@pytest.fixture
def engine():
    return armed(TwinEngine(preset("nominal"), TwinSettings(laser=LaserModel(noise_m=0.0))))


@pytest.mark.parametrize("delay", [0.0, 0.003])
def test_trigger_is_high_from_the_first_setpoint_to_the_last(delay):
    eng = armed(TwinEngine(preset("nominal"), TwinSettings(trigger_delay_s=delay)))
    run(eng, 100)
    eng.command_move(math.pi / 4, 1.0)
    chunks = run(eng, 1200)
    edges = [e for c in chunks for e in c.trigger]
    # commanded at step 100 (a control tick): the first setpoint is the next tick, 4 ms later
    assert edges == [(pytest.approx(0.104 + delay), True), (pytest.approx(1.104 + delay), False)]
    moving = [m for c in chunks for m in c.moving]
    assert moving == [(pytest.approx(0.104), True), (pytest.approx(1.104), False)]
    # the setpoints published are exactly the first to the last
    ref_t = np.concatenate([c.reference_t for c in chunks])
    assert ref_t.min() == pytest.approx(0.104) and ref_t.max() == pytest.approx(1.104)
    assert len(ref_t) == 251
    assert not eng.moving


@pytest.mark.parametrize("commanded_at", [97, 98, 101])
def test_a_move_starts_at_the_next_control_tick(commanded_at):
    eng = armed(TwinEngine(preset("nominal"), TwinSettings()))
    run(eng, commanded_at)
    eng.command_move(math.pi / 4, 1.0)
    chunks = run(eng, 1200)
    rise = next(t for c in chunks for t, up in c.trigger if up)
    assert rise == pytest.approx(4e-3 * (commanded_at // 4 + 1))


def test_samples_are_on_the_daq_and_control_grids(engine):
    chunks = run(engine, 1000)
    laser_t = np.concatenate([c.laser_t for c in chunks])
    joint_t = np.concatenate([c.joint_t for c in chunks])
    # stamped when measured (2 ms of output lag before the sample); none before time 0
    assert np.allclose(np.diff(laser_t), 1e-3) and laser_t[0] == pytest.approx(0.0)
    assert len(laser_t) == 999
    assert len(joint_t) == 250 and np.allclose(np.diff(joint_t), 4e-3)


def test_lasers_read_standoff_plus_deflection(engine):
    engine.command_move(math.pi / 4, 1.0)
    chunks = run(engine, 300)
    ranges = np.concatenate([c.laser for c in chunks])
    assert np.all(np.isfinite(ranges))
    # accelerating in +: the link lags, deflection < 0, the range shrinks below the standoff
    assert ranges[250, 0] < 0.1 - 5e-5
    assert np.abs(ranges - 0.1).max() < 1e-3


def test_second_move_and_torque_off_are_refused(engine):
    engine.command_move(0.3, 1.0)
    with pytest.raises(MoveRejected, match="already running"):
        engine.command_move(0.5, 1.0)
    engine.enable(False)  # torque off stops the move first
    run(engine, 5)
    assert not engine.moving
    with pytest.raises(MoveRejected, match="torque is off"):
        engine.command_move(0.5, 1.0)


def test_stop_holds_the_present_angle(engine):
    engine.command_move(math.pi / 4, 1.0)
    run(engine, 500)
    assert engine.stop()
    chunks = run(engine, 500)
    angles = np.concatenate([c.joint[:, 0] for c in chunks])
    assert np.ptp(angles[10:]) < 1e-9
    assert 0.0 < angles[-1] < math.pi / 4
    assert [e[1] for c in chunks for e in c.trigger] == [False]
    engine.command_move(0.0, 1.0)  # a new move from where it stopped
    chunks = run(engine, 1100)
    assert np.concatenate([c.joint[:, 0] for c in chunks])[-1] == pytest.approx(0.0, abs=1e-9)


def test_same_seed_same_noise_and_different_seed_differs():
    a, b, c = (TwinEngine(preset("nominal"), TwinSettings(noise_seed=s)) for s in (1, 1, 2))
    la, lb, lc = (e.advance(100).laser for e in (a, b, c))
    assert np.array_equal(la, lb)
    assert not np.array_equal(la, lc)
    assert np.std(la[:, 0] - 0.1) == pytest.approx(12e-6, rel=0.3)


def test_laser_output_lags_and_holds_at_its_internal_rate():
    model = LaserModel(update_rate_hz=1500.0, lag_s=0.002)
    t = np.array([0.010, 0.011, 0.0115, 0.012])
    m = model.measurement_times(t)
    assert np.all(m <= t - 0.002 + 1e-12) and np.all(m > t - 0.002 - 1 / 1500)
    assert np.allclose(m * 1500, np.round(m * 1500))
    ideal = LaserModel(update_rate_hz=0.0, lag_s=0.0)
    assert np.array_equal(ideal.measurement_times(t), t)


def test_out_of_range_is_rep117():
    model = LaserModel(noise_m=0.0)
    r = model.ranges(np.array([-0.06, -0.01, 0.0, 0.03, 0.07]), rng=None)
    assert r[0] == -math.inf and r[-1] == math.inf
    assert r[1:4] == pytest.approx([0.09, 0.1, 0.13])


def test_node_parameters_map_onto_the_core():
    values = {"cable_pairs": 2, "payload_kg": 0.06, "segments": 10,
              "overrides": ["cables.pretension=3"], "limits.max_deg": 90.0}
    cfg = twin_config(values)
    assert (cfg.cables.pairs, cfg.payload.mass, cfg.link.segments) == (2, 0.06, 10)
    assert cfg.cables.pretension == 3.0
    assert twin_settings(values, cfg).limits.max_position == pytest.approx(math.pi / 2)


@pytest.mark.parametrize(
    ("values", "message"),
    [({"speed": -1.0}, "speed must be from 0"), ({"segments": 2.5}, "must be an integer"),
     ({"cable_pairs": 3}, "cable_pairs must be from 0 to 2"), ({"bogus": 1}, "unknown"),
     ({"overrides": ["pairs"]}, "KEY=VALUE"), ({"laser.tip_x_m": 0.9}, "not on the link"),
     ({"control_rate_hz": 300.0}, "whole multiple")],
)
def test_bad_node_parameters_are_named(values, message):
    with pytest.raises(ConfigError, match=message):
        cfg = twin_config(values)
        twin_settings(values, cfg)


def test_every_parameter_has_a_description_and_a_default_in_range():
    assert check({})  # the defaults pass their own checks
    assert all(p.description for p in PARAMETERS)


def test_twin_yaml_lists_every_parameter_with_its_default():
    import yaml

    from flm_sim.physics.config import presets_path

    data = yaml.safe_load((presets_path().parent / "twin.yaml").read_text())
    values = data["/**"]["ros__parameters"]
    assert values == {p.name: p.file_default for p in PARAMETERS}


@pytest.mark.parametrize("pairs", [0, 1, 2])
def test_chunking_does_not_change_a_run(pairs):
    a, b = (armed(TwinEngine(preset("nominal", {"cables.pairs": pairs}))) for _ in range(2))
    for eng in (a, b):
        eng.advance(50)
        eng.command_move(math.pi / 4, 0.8)
    la = np.concatenate([a.advance(10).laser for _ in range(80)])
    lb = np.concatenate([b.advance(200).laser for _ in range(4)])
    assert np.array_equal(la, lb)
    ja = np.concatenate([a.advance(10).joint for _ in range(10)])
    jb = b.advance(100).joint
    assert np.array_equal(ja, jb)


def test_the_twin_starts_disarmed_like_the_servo():
    engine = TwinEngine(preset("nominal"), TwinSettings())
    with pytest.raises(MoveRejected, match="torque is off; call hub/enable"):
        engine.command_move(0.3, 1.0)
    engine.enable(True)
    engine.command_move(0.3, 1.0)


@pytest.mark.parametrize("lag", [0.002, 0.0])
def test_laser_readings_ahead_of_the_present_are_those_the_run_will_produce(lag):
    # what flm emulate's DAQ sends while the twin's thread is a step or two behind it
    settings = TwinSettings(laser=LaserModel(noise_m=0.0, lag_s=lag))
    eng = armed(TwinEngine(preset("nominal"), settings))
    chunks = run(eng, 100)
    eng.command_move(math.pi / 4, 1.0)
    chunks += run(eng, 200)  # the link deflects: the readings change sample by sample
    ahead = round(lag / eng.dt)
    wanted = eng.step + np.arange(-5, ahead + 1)
    readings = eng.laser_readings(wanted * eng.dt, None)
    assert readings is not None
    # one sample more than the lag ahead of the present is not simulated yet
    assert eng.laser_readings(np.array([(eng.step + ahead + 1) * eng.dt]), None) is None
    chunks += run(eng, ahead + 10)
    produced = {round((t + lag) / eng.dt): row for c in chunks
                for t, row in zip(c.laser_t.tolist(), c.laser.tolist(), strict=True)}
    assert np.ptp(readings[:, 0]) > 1e-7
    for k, row in zip(wanted.tolist(), readings.tolist(), strict=True):
        assert row == pytest.approx(produced[k], abs=1e-12), k


def test_the_cables_marker_runs_from_each_hub_anchor_to_its_attachment_on_the_link():
    config = preset("nominal").with_overrides({"cables.pairs": 2,
                                               "cables.attach_x": [0.5, 0.3]})
    eng = armed(TwinEngine(config, TwinSettings(laser=LaserModel(noise_m=0.0))))
    eng.command_move(math.radians(20.0), 1.0)
    chunks = [c for c in run(eng, 800) if len(c.curve_t)]
    assert chunks and all(c.cable_anchors_y == (0.07, -0.07, 0.07, -0.07) for c in chunks)
    for c in chunks:
        # the first pair's ends are the curve's tip; the second pair's lie on the curve at
        # 0.3 m of arc, between the joints around it
        assert np.allclose(c.cable_ends[:, 0], c.curves[:, -1])
        assert np.allclose(c.cable_ends[:, 1], c.curves[:, -1])
        seg = config.link.length / config.link.segments
        i = int(0.3 / seg)
        lo, hi = c.curves[:, i], c.curves[:, i + 1]
        assert np.all(np.linalg.norm(c.cable_ends[:, 2] - lo, axis=1) <= seg + 1e-12)
        assert np.all(np.linalg.norm(c.cable_ends[:, 2] - hi, axis=1) <= seg + 1e-12)
        assert c.cable_tensions.shape == (len(c.curve_t), 4)
    assert max(float(c.cable_tensions.max()) for c in chunks) > 0.0  # the move pulls
