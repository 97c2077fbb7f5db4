import numpy as np
import pytest

from commsnav.core.mission.loader import load_mission
from commsnav.core.sim.events import EventState, ResolvedEvent, resolve_events, update_events

DT = 0.05


def simulate(events, trajectory, steps):
    """Run update_events over steps t = s * DT; trajectory(s) gives the (N, 2) formation."""
    state = EventState.initial(len(events))
    stalled, failed, notices = [], [], []
    for s in range(steps):
        state, st_mask, f_mask, new = update_events(events, state, s * DT, trajectory(s))
        stalled.append(st_mask)
        failed.append(f_mask)
        notices.extend(new)
    return state, np.array(stalled), np.array(failed), notices


def still(n):
    return lambda s: np.zeros((n, 2)) + np.arange(n)[:, None] * 3.0


def test_time_stall_freezes_exactly_that_robot_for_exactly_its_duration():
    ev = (ResolvedEvent(robot=1, robot_id="r1", kind="motor_stall", at_time=1.0, duration=2.0),)
    _, stalled, failed, notices = simulate(ev, still(3), 100)
    t = np.arange(100) * DT
    expected = (t >= 1.0 - 1e-9) & (t < 3.0 - 1e-9)  # active for t in [t0, t0 + duration)
    np.testing.assert_array_equal(stalled[:, 1], expected)
    assert stalled[:, 1].sum() == round(2.0 / DT)
    assert not stalled[:, [0, 2]].any() and not failed.any()
    assert [(n.phase, n.t) for n in notices] == [("start", pytest.approx(1.0)), ("end", pytest.approx(3.0))]
    assert "r1" in str(notices[0]) and "stall" in notices[0].text


def test_point_trigger_fires_once_at_first_arrival():
    # Robot 0 walks along x at 1 m/s, passes (5, 0), leaves, comes back at step 200.
    def traj(s):
        x = s * DT if s < 150 else max(0.0, 7.5 - (s - 150) * DT)
        return np.array([[x, 0.0], [0.0, 5.0]])

    ev = (
        ResolvedEvent(robot=0, robot_id="a", kind="motor_stall", point=(5.0, 0.0), within=0.5, duration=1.0),
    )
    state, stalled, _, notices = simulate(ev, traj, 400)
    first = int(np.argmax(stalled[:, 0]))
    assert first * DT == pytest.approx(4.5)  # first step within 0.5 m
    assert state.fired_at[0] == pytest.approx(4.5)
    assert stalled[:, 0].sum() == round(1.0 / DT)
    assert [n.phase for n in notices] == ["start", "end"]  # no second firing on the way back


def test_failure_is_permanent_and_time_or_point_triggered():
    events = (
        ResolvedEvent(robot=2, robot_id="c", kind="failure", at_time=0.5),
        ResolvedEvent(robot=0, robot_id="a", kind="failure", point=(0.0, 0.0), within=0.1),
    )
    _, stalled, failed, notices = simulate(events, still(3), 60)
    t = np.arange(60) * DT
    np.testing.assert_array_equal(failed[:, 2], t >= 0.5 - 1e-9)
    assert failed[:, 0].all()  # robot 0 starts at the point
    assert not failed[:, 1].any() and not stalled.any()
    assert sorted(n.robot_id for n in notices) == ["a", "c"] and all(n.phase == "start" for n in notices)


def test_overlapping_stalls_and_state_is_pure():
    events = (
        ResolvedEvent(robot=0, robot_id="a", kind="motor_stall", at_time=0.0, duration=1.0),
        ResolvedEvent(robot=0, robot_id="a", kind="motor_stall", at_time=0.5, duration=1.0),
    )
    s0 = EventState.initial(2)
    x = np.zeros((1, 2))
    s1, stalled, _, _ = update_events(events, s0, 0.0, x)
    assert s0 == EventState.initial(2) and s1.fired_at == (0.0, None) and stalled[0]
    _, stalled, _, _ = simulate(events, lambda s: x, 60)
    assert stalled[:, 0].sum() == round(1.5 / DT)


def test_bad_events_and_state_are_rejected():
    with pytest.raises(ValueError):
        ResolvedEvent(robot=0, robot_id="a", kind="motor_stall", at_time=1.0)
    with pytest.raises(ValueError):
        ResolvedEvent(robot=0, robot_id="a", kind="failure", at_time=1.0, point=(0.0, 0.0))
    with pytest.raises(ValueError):
        ResolvedEvent(robot=0, robot_id="a", kind="failure", at_time=1.0, duration=3.0)
    ev = (ResolvedEvent(robot=4, robot_id="e", kind="failure", at_time=1.0),)
    with pytest.raises(ValueError):
        update_events(ev, EventState.initial(1), 0.0, np.zeros((3, 2)))
    with pytest.raises(ValueError):
        update_events(ev, EventState.initial(2), 0.0, np.zeros((5, 2)))


def test_levine_stall_resolves_to_support2_at_c():
    mission = load_mission("levine-stall")
    (ev,) = resolve_events(mission)
    assert ev.robot == mission.index("support2") and ev.robot_id == "support2"
    assert ev.kind == "motor_stall" and ev.at_time is None
    assert ev.point == mission.point("C") == (16.5, 1.0)
    assert ev.within == 1.0 and ev.duration == 120.0


def test_levine_corner_has_no_events():
    assert resolve_events(load_mission("levine-corner")) == ()


def test_resolve_time_triggers_and_coordinate_points():
    from dataclasses import replace

    from commsnav.core.mission import FailureEvent, PointTrigger, StallEvent, TimeTrigger

    mission = load_mission("levine-stall")
    sim = mission.spec.simulation.model_copy(
        update={
            "events": [
                FailureEvent(type="failure", robot="support1", trigger=TimeTrigger(at_time=30.0)),
                StallEvent(
                    type="motor_stall",
                    robot="sensing",
                    trigger=PointTrigger(at_point=(4.0, 2.0)),
                    duration=5.0,
                ),
            ]
        }
    )
    events = resolve_events(replace(mission, spec=mission.spec.model_copy(update={"simulation": sim})))
    assert events == (
        ResolvedEvent(robot=1, robot_id="support1", kind="failure", at_time=30.0),
        ResolvedEvent(
            robot=4, robot_id="sensing", kind="motor_stall", point=(4.0, 2.0), within=0.5, duration=5.0
        ),
    )


def test_a_stall_notice_says_started_with_its_duration_and_the_end_notice_says_ended():
    """Guards the log text: the start and end of a stall must not be swapped or merged."""
    ev = (ResolvedEvent(robot=0, robot_id="r0", kind="motor_stall", at_time=0.5, duration=1.5),)
    _, _, _, notices = simulate(ev, still(2), 60)
    start, end = notices
    assert "started" in start.text and "lasts 1.5 s" in start.text and "ended" not in start.text
    assert "ended" in end.text and "started" not in end.text
    assert (start.phase, end.phase) == ("start", "end")


def test_notices_are_values_that_cannot_be_changed_after_logging():
    """A notice handed to the log is frozen (and hashable): nobody can rewrite what was logged."""
    ev = (ResolvedEvent(robot=0, robot_id="r0", kind="failure", at_time=0.0),)
    _, _, _, (notice,) = simulate(ev, still(1), 2)
    with pytest.raises(AttributeError):
        notice.t = 5.0  # type: ignore[misc]
    assert len({notice, notice}) == 1


@pytest.mark.parametrize("robot", [-1, 2])
def test_an_event_naming_a_robot_outside_the_formation_is_an_error(robot):
    """A negative index must not silently hit the last robot."""
    ev = (ResolvedEvent(robot=robot, robot_id="rX", kind="failure", at_time=0.0),)
    with pytest.raises(ValueError, match="names robot"):
        update_events(ev, EventState.initial(1), 0.0, np.zeros((2, 2)))


def test_a_point_trigger_measures_the_distance_in_both_coordinates():
    """A trigger at (3, 2): a robot passing at y = -2 (mirror image) does not fire it, one
    passing through (3, 2) does, and the notice names the point as (x, y)."""
    ev = (ResolvedEvent(robot=0, robot_id="r0", kind="failure", point=(3.0, 2.0), within=0.5),)
    _, _, failed, _ = simulate(ev, lambda s: np.array([[s * 0.1, -2.0]]), 60)
    assert not failed.any()
    _, _, failed, notices = simulate(ev, lambda s: np.array([[s * 0.1, 2.0]]), 60)
    assert failed[-1, 0] and "within 0.50 m of (3.00, 2.00)" in notices[0].text


@pytest.mark.parametrize("kwargs", [
    dict(kind="motor_stall", at_time=1.0, duration=0.0),
    dict(kind="motor_stall", at_time=1.0, duration=-1.0),
    dict(kind="motor_stall", at_time=1.0),
    dict(kind="failure", at_time=1.0, duration=5.0),
    dict(kind="failure", point=(1.0, 1.0), within=0.0),
    dict(kind="failure", point=(1.0, 1.0), within=-1.0),
    dict(kind="failure"),
    dict(kind="failure", at_time=1.0, point=(1.0, 1.0)),
])
def test_an_inconsistent_event_is_refused(kwargs):
    """A stall needs a positive duration, a failure none, a point trigger a positive radius,
    and an event exactly one trigger (each bound, not only a typical bad value)."""
    with pytest.raises(ValueError):
        ResolvedEvent(robot=0, robot_id="r", **kwargs)


def test_a_time_triggered_event_does_not_need_a_radius():
    ev = ResolvedEvent(robot=0, robot_id="r", kind="failure", at_time=2.0, within=0.0)
    assert ev.describe_trigger() == "at t=2.00 s"


@pytest.mark.parametrize("fired,ended", [(2, 1), (0, 1), (1, 2), (1, 0)])
def test_a_state_for_other_events_is_refused(fired, ended):
    """Either length of the state off by one is an error (not only both)."""
    ev = (ResolvedEvent(robot=0, robot_id="r", kind="failure", at_time=1.0),)
    state = EventState(fired_at=(None,) * fired, ended=(False,) * ended)
    with pytest.raises(ValueError, match="state is for"):
        update_events(ev, state, 0.0, np.zeros((1, 2)))


def test_events_and_their_state_are_frozen():
    import dataclasses

    ev = ResolvedEvent(robot=0, robot_id="r", kind="failure", at_time=1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        ev.at_time = 0.0  # type: ignore[misc]
    state = EventState.initial(1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.ended = (True,)  # type: ignore[misc]
