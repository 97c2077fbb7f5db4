"""Waypoint curator of the hybrid system (paper section 3.3).

The outer loop hands each robot timed waypoints ``X_i = {x~_i(tau_w)}``. The curator keeps the
robot's goal ``x_i0`` at waypoint ``w`` and moves it to ``w + 1`` only when both

* the robot is within ``delta`` of the current waypoint, ``||x_i - x_i0|| <= delta``, and
* the planned time between the two waypoints has elapsed since the current one was issued,
  ``t - t_w > tau_{w+1} - tau_w``.

The first rule keeps the robot on its planned path, the second keeps the team in step with
the plan (a fast robot waits; nobody runs ahead of the formation the planner checked). The
last waypoint is kept forever. At most one waypoint is advanced per call: the new waypoint's
timer starts at ``t``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from commsnav.core.arrays import FloatArray, length


@dataclass(frozen=True)
class CuratorState:
    """Which waypoint is the goal, and since when.

    Attributes:
        index: Index ``w`` of the current waypoint.
        issued_at: Time ``t_w`` at which it became the goal [s].
    """

    index: int
    issued_at: float


def start_curator(t0: float) -> CuratorState:
    """State at the start of a mission: the first waypoint, issued at ``t0``."""
    return CuratorState(index=0, issued_at=float(t0))


def curate(
    state: CuratorState,
    t: float,
    position: FloatArray,
    waypoints: FloatArray,
    times: FloatArray,
    delta: float,
) -> CuratorState:
    """Advance to the next waypoint when both rules of section 3.3 hold.

    Args:
        state: Current curator state.
        t: Current time [s].
        position: Robot position, shape (2,).
        waypoints: This robot's waypoints, shape (W, 2).
        times: Their planned times ``tau_w``, shape (W,), non-decreasing.
        delta: Distance tolerance [m].

    Returns:
        The new state (the same object if nothing changes).

    Raises:
        ValueError: If the shapes disagree or the index is out of range.
    """
    wp = np.asarray(waypoints, dtype=np.float64)
    tau = np.asarray(times, dtype=np.float64)
    if wp.ndim != 2 or wp.shape[1] != 2 or tau.shape != (wp.shape[0],) or wp.shape[0] == 0:
        raise ValueError("waypoints must be (W, 2) with W >= 1 and times (W,)")
    w = state.index
    if not 0 <= w < wp.shape[0]:
        raise ValueError(f"waypoint index {w} outside 0..{wp.shape[0] - 1}")
    if w == wp.shape[0] - 1:
        return state
    close = length(np.asarray(position, dtype=np.float64) - wp[w]) <= delta
    due = t - state.issued_at > tau[w + 1] - tau[w]
    if close and due:
        return CuratorState(index=w + 1, issued_at=float(t))
    return state


def goal(state: CuratorState, waypoints: FloatArray) -> FloatArray:
    """The current goal ``x_i0``, shape (2,)."""
    return np.array(np.asarray(waypoints, dtype=np.float64)[state.index], dtype=np.float64)
