"""Simulation events: motor stalls and permanent failures (paper section 4.2).

A mission lists events by robot id and named location; :func:`resolve_events` turns them into
:class:`ResolvedEvent` (robot index, point coordinates) once. The runner then calls
:func:`update_events` at every motion step with the step's time and formation; it is pure:
an :class:`EventState` in, a new one out.

Discrete-time rule (time steps t_0, t_1, ... of the runner):

* a time trigger fires at the first step with ``t >= at_time``;
* a point trigger fires at the first step at which the robot is within ``within`` of the point
  (distance <= within), and never again, even if the robot leaves and comes back;
* a stall fired at step time t0 is active for steps with ``t0 <= t < t0 + duration``: with
  aligned steps (duration a multiple of dt) the robot is frozen for exactly ``duration / dt``
  steps and moves again at the step ``t = t0 + duration``;
* a failure is active from its firing step on, for good.

Comparisons allow ``TIME_EPS`` so that step times computed as ``k * dt`` in floating point
land on the intended side of a boundary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from commsnav.core.arrays import BoolArray, FloatArray
from commsnav.core.mission import Mission, PointTrigger, StallEvent, TimeTrigger

TIME_EPS = 1e-9
EventKind = Literal["motor_stall", "failure"]


@dataclass(frozen=True)
class ResolvedEvent:
    """An event with its robot as an index and its point as coordinates.

    Exactly one of ``at_time`` and ``point`` is set.

    Attributes:
        robot: robot index.
        robot_id: robot id, for logs.
        kind: ``"motor_stall"`` or ``"failure"``.
        at_time: time trigger, seconds, or None.
        point: point trigger (x, y), metres, or None.
        within: point trigger radius, metres.
        duration: stall length, seconds; None for a failure (permanent).
    """

    robot: int
    robot_id: str
    kind: EventKind
    at_time: float | None = None
    point: tuple[float, float] | None = None
    within: float = 0.5
    duration: float | None = None

    def __post_init__(self) -> None:
        """Check the trigger and duration are consistent with the kind."""
        if (self.at_time is None) == (self.point is None):
            raise ValueError("give exactly one of at_time and point")
        if self.kind == "motor_stall" and (self.duration is None or self.duration <= 0.0):
            raise ValueError("a motor stall needs a duration > 0")
        if self.kind == "failure" and self.duration is not None:
            raise ValueError("a failure is permanent: no duration")
        if self.point is not None and self.within <= 0.0:
            raise ValueError("within must be > 0")

    def describe_trigger(self) -> str:
        """The trigger in words, e.g. ``at t=10.0 s`` or ``within 1.00 m of (16.50, 1.00)``."""
        if self.point is not None:
            return f"within {self.within:.2f} m of ({self.point[0]:.2f}, {self.point[1]:.2f})"
        return f"at t={self.at_time:.2f} s"


@dataclass(frozen=True)
class EventState:
    """Which events have fired and ended.

    Attributes:
        fired_at: per event, the step time it fired, or None.
        ended: per event, whether its end has been reported (stalls only).
    """

    fired_at: tuple[float | None, ...]
    ended: tuple[bool, ...]

    @classmethod
    def initial(cls, n_events: int) -> EventState:
        """The state before any event has fired."""
        return cls(fired_at=(None,) * n_events, ended=(False,) * n_events)


@dataclass(frozen=True)
class EventNotice:
    """A change worth logging: an event started or ended.

    Attributes:
        t: step time, seconds.
        event: index of the event in the resolved tuple.
        robot: robot index.
        robot_id: robot id.
        kind: the event's kind.
        phase: ``"start"`` or ``"end"``.
        text: one line for a log.
    """

    t: float
    event: int
    robot: int
    robot_id: str
    kind: EventKind
    phase: Literal["start", "end"]
    text: str

    def __str__(self) -> str:
        """The log line."""
        return self.text


def resolve_events(mission: Mission) -> tuple[ResolvedEvent, ...]:
    """The mission's simulation events with indices and coordinates.

    Args:
        mission: a loaded mission (ids and locations already checked by the loader).

    Returns:
        One :class:`ResolvedEvent` per event, in file order.
    """
    out: list[ResolvedEvent] = []
    for ev in mission.spec.simulation.events:
        trig = ev.trigger
        duration = float(ev.duration) if isinstance(ev, StallEvent) else None
        point = mission.point(trig.at_point) if isinstance(trig, PointTrigger) else None
        out.append(
            ResolvedEvent(
                robot=mission.index(ev.robot),
                robot_id=ev.robot,
                kind=ev.type,
                at_time=float(trig.at_time) if isinstance(trig, TimeTrigger) else None,
                point=point,
                within=float(trig.within) if isinstance(trig, PointTrigger) else 0.5,
                duration=duration,
            )
        )
    return tuple(out)


def update_events(
    events: tuple[ResolvedEvent, ...],
    state: EventState,
    t: float,
    positions: FloatArray,
) -> tuple[EventState, BoolArray, BoolArray, list[EventNotice]]:
    """Fire and end events at one motion step.

    Args:
        events: the resolved events.
        state: what has happened so far (``EventState.initial(len(events))`` at the start).
        t: the step's time, seconds (non-decreasing from call to call).
        positions: (N, 2) formation at this step.

    Returns:
        The new state; (N,) masks of robots stalled and failed at this step; the events that
        started or ended at this step, in event order.

    Raises:
        ValueError: if the state does not match the events or a robot index is out of range.
    """
    x = np.asarray(positions, dtype=np.float64)
    n = x.shape[0]
    if len(state.fired_at) != len(events) or len(state.ended) != len(events):
        raise ValueError(f"state is for {len(state.fired_at)} events, got {len(events)}")
    stalled = np.zeros(n, dtype=np.bool_)
    failed = np.zeros(n, dtype=np.bool_)
    fired = list(state.fired_at)
    ended = list(state.ended)
    notices: list[EventNotice] = []
    for e, ev in enumerate(events):
        if not 0 <= ev.robot < n:
            raise ValueError(f"event {e} names robot {ev.robot}, formation has {n}")
        t0 = fired[e]
        if t0 is None and _triggered(ev, t, x[ev.robot]):
            t0 = fired[e] = t
            notices.append(_notice(e, ev, t, "start"))
        if t0 is None or ended[e]:
            continue
        if ev.kind == "failure":
            failed[ev.robot] = True
        elif ev.duration is not None and t < t0 + ev.duration - TIME_EPS:
            stalled[ev.robot] = True
        else:
            ended[e] = True
            notices.append(_notice(e, ev, t, "end"))
    return EventState(tuple(fired), tuple(ended)), stalled, failed, notices


def _triggered(ev: ResolvedEvent, t: float, here: FloatArray) -> bool:
    if ev.at_time is not None:
        return t >= ev.at_time - TIME_EPS
    assert ev.point is not None
    return math.hypot(float(here[0]) - ev.point[0], float(here[1]) - ev.point[1]) <= ev.within


def _notice(e: int, ev: ResolvedEvent, t: float, phase: Literal["start", "end"]) -> EventNotice:
    if ev.kind == "failure":
        text = f"t={t:.2f} s: {ev.robot_id} failed ({ev.describe_trigger()}); permanent"
    elif phase == "start":
        text = (
            f"t={t:.2f} s: {ev.robot_id} motor stall started ({ev.describe_trigger()}); "
            f"lasts {ev.duration:.1f} s"
        )
    else:
        text = f"t={t:.2f} s: {ev.robot_id} motor stall ended"
    return EventNotice(
        t=t, event=e, robot=ev.robot, robot_id=ev.robot_id, kind=ev.kind, phase=phase, text=text
    )
