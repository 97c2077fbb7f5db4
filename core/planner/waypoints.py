"""Waypoint generator (paper section 3.3): timed per-robot waypoints with their routing.

The planned path is a polyline of formations. The generator walks every segment through the
formations its motion check evaluated (:func:`~commsnav.core.planner.validity.motion_fractions`)
and keeps, greedily, the furthest one that no robot is more than ``waypoint_step`` away from;
every path vertex is a waypoint too. So every waypoint formation is one the planner checked,
and the piece between two waypoints is checked at the same formations as the whole segment.

The duration of a step is the longest time any robot needs for its move at its own maximum
speed (the slowest robot relative to its move sets the pace); tau_0 = 0. At every waypoint
the robust routing is solved once more to record alpha (N, N, K) and the slack s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.errors import PlanningError
from commsnav.core.planner.validity import Validity, motion_fractions


@dataclass(frozen=True)
class Waypoints:
    """Timed waypoints of the whole team.

    Attributes:
        times: (W,) tau_w, seconds from the start, tau_0 = 0.
        formations: (W, N, 2) positions.
        alpha: (W, N, N, K) routing at each waypoint.
        slack: (W,) routing slack s at each waypoint.
    """

    times: FloatArray
    formations: FloatArray
    alpha: FloatArray
    slack: FloatArray


def resample(path: FloatArray, resolution: float, step: float) -> FloatArray:
    """Formations along ``path`` (P, N, 2) with no robot moving more than ``step`` between two.

    Args:
        path: the planned formations.
        resolution: the motion check resolution the path was validated with.
        step: the largest move of any robot between consecutive waypoints, m.

    Returns:
        (W, N, 2) formations, the path's vertices among them.
    """
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        frac = motion_fractions(a, b, resolution)
        move = float(np.max(np.linalg.norm(b - a, axis=1), initial=0.0))
        if move <= 0.0:
            continue
        here = 0.0
        while here < 1.0:
            reach = here + step / move + 1e-12
            ahead = frac[(frac > here) & (frac <= reach)]
            here = float(ahead[-1]) if ahead.size else float(frac[frac > here][0])
            out.append(a + here * (b - a))
    return np.stack(out)


def step_times(formations: FloatArray, speeds: FloatArray) -> FloatArray:
    """tau_w: each step lasts max_i |move_i| / speed_i; tau_0 = 0."""
    if len(formations) < 2:
        return np.zeros(len(formations))
    moves = np.linalg.norm(np.diff(formations, axis=0), axis=-1)  # (W-1, N); x_i(tau_w), sec 3.3
    return np.concatenate([[0.0], np.cumsum(np.max(moves / speeds[None, :], axis=1))])


def make_waypoints(path: FloatArray, validity: Validity, step: float) -> Waypoints:
    """Waypoints of a valid path, timed by the robots' speeds, with alpha and slack each.

    Raises:
        PlanningError: the routing of a waypoint turns out infeasible (it was checked while
            planning, so this means the solver and its cheap checks disagree).
    """
    robots = validity.mission.spec.robots
    speeds = np.array([r.max_speed for r in robots], dtype=np.float64)
    forms = resample(path, validity.resolution, step)
    alpha, slack = [], []
    for w, f in enumerate(forms):
        result = validity.route(f)  # alpha (eq. 2, 5) and slack s at tau_w
        if not result.feasible:
            raise PlanningError(
                f"waypoint {w}: routing slack {result.slack:.4f} is below the margin "
                f"{validity.margin} although the planner accepted it ({result.status})"
            )
        alpha.append(result.alpha)
        slack.append(result.slack)
    return Waypoints(step_times(forms, speeds), forms, np.stack(alpha), np.asarray(slack))
