import math

import pytest

from flm_common.move_validation import (
    CommandGate,
    MoveLimits,
    MoveRejected,
    TrajectoryPoint,
    validate_move,
    validate_trajectory,
)

LIMITS = MoveLimits(min_position=-math.pi / 2, max_position=math.pi / 2, max_velocity=2.0,
                    max_acceleration=8.0)


def test_the_papers_move_is_accepted():
    move = validate_move(0.0, math.pi / 4, 1.0, LIMITS, moving=False)
    assert move.target == pytest.approx(math.pi / 4)
    assert move.duration == 1.0


@pytest.mark.parametrize(
    ("target", "duration", "moving", "message"),
    [
        (math.nan, 1.0, False, "target is not finite"),
        (0.5, math.inf, False, "duration is not finite"),
        (0.5, 0.0, False, "duration must be > 0"),
        (0.5, -1.0, False, "duration must be > 0"),
        (2.0, 5.0, False, "outside the position limits"),
        (-2.0, 5.0, False, "outside the position limits"),
        (1.5, 1.0, False, "exceeds the velocity limit"),
        (0.3, 0.3, False, "exceeds the acceleration limit"),
        (0.5, 1.0, True, "already running"),
    ],
)
def test_bad_moves_are_rejected_with_their_reason(target, duration, moving, message):
    with pytest.raises(MoveRejected, match=message):
        validate_move(0.0, target, duration, LIMITS, moving=moving)


def test_rejection_suggests_a_feasible_duration():
    with pytest.raises(MoveRejected) as info:
        validate_move(0.0, 1.5, 1.0, LIMITS, moving=False)
    suggested = float(str(info.value).rsplit("at least ", 1)[1].split(" s")[0])
    assert validate_move(0.0, 1.5, suggested * 1.001, LIMITS, moving=False).peak_rate <= 2.0


def test_trajectory_message_contents():
    points = [TrajectoryPoint([math.pi / 4], 1.0)]
    move = validate_trajectory(["hub_joint"], points, 0.0, LIMITS, moving=False)
    assert move.target == pytest.approx(math.pi / 4)
    assert move.duration == 1.0


@pytest.mark.parametrize(
    ("names", "points", "message"),
    [
        (["elbow"], [TrajectoryPoint([0.1], 1.0)], "joint_names must be"),
        (["hub_joint", "x"], [TrajectoryPoint([0.1, 0.2], 1.0)], "joint_names must be"),
        (["hub_joint"], [], "has 0 points; a hub move is one point"),
        (["hub_joint"], [TrajectoryPoint([0.1], 0.5), TrajectoryPoint([0.2], 1.0)],
         "has 2 points; a hub move is one point"),
        (["hub_joint"], [TrajectoryPoint([], 1.0)], "exactly one position"),
        (["hub_joint"], [TrajectoryPoint([0.1], 0.0)], "duration must be > 0"),
    ],
)
def test_bad_trajectory_messages_are_rejected(names, points, message):
    with pytest.raises(MoveRejected, match=message):
        validate_trajectory(names, points, 0.0, LIMITS, moving=False)


@pytest.mark.parametrize("bad", [{"min_position": 1.0, "max_position": 0.0},
                                 {"max_velocity": 0.0}, {"max_acceleration": math.nan}])
def test_inconsistent_limits_are_refused(bad):
    values = {"min_position": -1.0, "max_position": 1.0, "max_velocity": 1.0,
              "max_acceleration": 1.0} | bad
    with pytest.raises(ValueError):
        MoveLimits(**values)


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_commands_faster_than_the_limit_are_refused_per_kind():
    clock = FakeClock()
    gate = CommandGate(0.5, clock)
    gate.admit("motion", "hub/move")
    gate.admit("enable", "hub/enable")  # another kind: its own limit
    clock.t += 0.2
    with pytest.raises(MoveRejected, match=r"hub/move 0\.200 s after the last one; at most one "
                                           r"per 0\.5 s \(parameter commands\.min_interval_s\)"):
        gate.admit("motion", "hub/move")
    clock.t += 0.31  # 0.51 s after the last one admitted: a refusal does not restart the wait
    gate.admit("motion", "hub/trajectory")
    assert gate.refused == 1


def test_no_limit_admits_a_storm():
    gate = CommandGate(0.0, FakeClock())
    for _ in range(1000):
        gate.admit("motion", "hub/move")
    assert gate.refused == 0


@pytest.mark.parametrize("interval", [-1.0, math.nan, math.inf])
def test_a_bad_limit_is_refused(interval):
    with pytest.raises(ValueError, match="min_interval_s"):
        CommandGate(interval)


@pytest.mark.parametrize("duration", [5e-324, 1e-6, 1e308, 3601.0])
def test_durations_the_arithmetic_cannot_take_are_refused(duration):
    with pytest.raises(MoveRejected, match="is outside"):
        validate_move(0.0, 0.1, duration, LIMITS, moving=False)
