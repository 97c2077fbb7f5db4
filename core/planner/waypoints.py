"""Waypoint generator (paper section 3.3): timed per-robot waypoints with their routing.

The paper chooses the waypoint times tau_w so that the sub-problem between two consecutive
waypoints is free of local minima for the distributed controller. Here that criterion reads:
from the current waypoint, the next one is the **farthest** formation along the planned path
such that the straight move to it, all robots together, is a valid motion
(:meth:`~commsnav.core.planner.validity.Validity.motion_ok`, the planner's own check):

* every mobile robot's disc of radius + clearance sweeps through free space (exact),
* every pair stays ``max(safe_distance, r_i + r_j)`` apart along the simultaneous straight
  motion (closed form),
* the robust routing is feasible (``s >= margin``) at every formation ``a + f (b - a)``
  where the fastest robot has travelled a multiple of ``planner.resolution`` metres from
  ``a``, and at ``b`` (:func:`~commsnav.core.planner.validity.motion_fractions`).

So each robot's straight line to its waypoint is collision free and inside every
communication obstacle's positive set (the robust margin bounds the mean margin of eq. 7
from below): the navigation function's attraction leads straight to the waypoint along a
path where no obstacle function vanishes. (This is the sufficient condition the criterion
names; the obstacles' repulsion near walls is the controller's, not re-checked here.)

The candidates are the formations the planner's motion checks evaluated: every path vertex
and every ``resolution`` metres of the fastest robot along each segment. A candidate on the
current waypoint's own segment needs no new check (its checks are a subset of the segment's,
:func:`motion_fractions` counts from the segment's start); one beyond a path vertex costs a
:meth:`Validity.motion_ok`. ``planner.waypoint_step`` is the upper bound: only candidates
that no robot is more than ``waypoint_step`` away from (in a straight line, every candidate
up to it too) are considered. They are tried farthest first; the first valid one is taken,
and the farthest candidate on the current segment always is (it is how the old fixed-step
generator chose, so the new one never gives more waypoints than it). Vertices listed in
``keep`` (a patrol's sensing locations) are always waypoints.

The duration of a step is the longest time any robot needs for its move at its own maximum
speed (the slowest robot relative to its move sets the pace); tau_0 = 0. At every waypoint
the robust routing is solved once more to record alpha (N, N, K) and the slack s.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from commsnav.core.arrays import FloatArray, IntArray
from commsnav.core.errors import PlanningError
from commsnav.core.planner.validity import Validity, motion_fractions

MotionCheck = Callable[[FloatArray, FloatArray], bool]
"""Whether the straight motion between two formations (N, 2) is valid."""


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


@dataclass(frozen=True)
class Candidates:
    """The formations along a path that its motion checks evaluated, in order.

    Attributes:
        formations: (C, N, 2); ``formations[0]`` is the path's first vertex.
        first: (C,) index of the candidate that starts the path segment candidate k lies on
            (the piece from any candidate c >= first[k] to k lies on one checked segment).
        vertex: (P,) the candidate index of every path vertex.
    """

    formations: FloatArray
    first: IntArray
    vertex: IntArray


def candidates(path: FloatArray, resolution: float) -> Candidates:
    """The checked formations of ``path`` (P, N, 2): vertices and motion check fractions."""
    forms, first, vertex = [path[0]], [0], [0]
    for a, b in zip(path[:-1], path[1:], strict=True):
        start = len(forms) - 1
        if float(np.max(np.linalg.norm(b - a, axis=1), initial=0.0)) > 0.0:
            for f in motion_fractions(a, b, resolution):
                forms.append(a + f * (b - a))
                first.append(start)
        vertex.append(len(forms) - 1)
    return Candidates(np.stack(forms), np.asarray(first, dtype=np.int64),
                      np.asarray(vertex, dtype=np.int64))


def _never(a: FloatArray, b: FloatArray) -> bool:
    return False


def choose(path: FloatArray, resolution: float, step: float, valid: MotionCheck = _never,
           keep: Sequence[int] = ()) -> IntArray:
    """Indices into :func:`candidates` of the waypoints, by the farthest-valid rule.

    Args:
        path: (P, N, 2) the planned formations; every segment a valid motion.
        resolution: the motion check resolution the path was validated with.
        step: the largest move of any robot between consecutive waypoints, m.
        valid: the motion check for a straight move that leaves the current segment (the
            default accepts none: the fixed-step generator, every vertex a waypoint).
        keep: path vertex indices that must be waypoints (the first and last always are).

    Returns:
        (W,) increasing candidate indices, 0 and the last among them.
    """
    return _choose(candidates(path, resolution), step, valid, keep)


def _choose(cand: Candidates, step: float, valid: MotionCheck, keep: Sequence[int]) -> IntArray:
    """:func:`choose` on candidates already built."""
    forms, first = cand.formations, cand.first
    last = len(forms) - 1
    stops = np.unique(np.append(cand.vertex[np.asarray(keep, dtype=np.int64)], last))
    out, c = [0], 0
    while c < last:
        stop = int(stops[np.searchsorted(stops, c, side="right")])
        move = np.max(np.linalg.norm(forms[c + 1:stop + 1] - forms[c], axis=-1), axis=-1)
        beyond = np.flatnonzero(move > step + 1e-9)
        horizon = c + (int(beyond[0]) if beyond.size else stop - c)
        k = max(horizon, c + 1)  # a segment longer than the step: its next check
        while k > c + 1 and first[k] > c and not valid(forms[c], forms[k]):
            k -= 1
        out.append(k)
        c = k
    return np.asarray(out, dtype=np.int64)


def resample(path: FloatArray, resolution: float, step: float, valid: MotionCheck = _never,
             keep: Sequence[int] = ()) -> FloatArray:
    """Waypoint formations (W, N, 2) along ``path`` (see :func:`choose` for the arguments)."""
    cand = candidates(path, resolution)
    return cand.formations[_choose(cand, step, valid, keep)]


def step_times(formations: FloatArray, speeds: FloatArray) -> FloatArray:
    """tau_w: each step lasts max_i |move_i| / speed_i; tau_0 = 0."""
    if len(formations) < 2:
        return np.zeros(len(formations))
    moves = np.linalg.norm(np.diff(formations, axis=0), axis=-1)  # (W-1, N); x_i(tau_w), sec 3.3
    return np.concatenate([[0.0], np.cumsum(np.max(moves / speeds[None, :], axis=1))])


def make_waypoints(path: FloatArray, validity: Validity, step: float,
                   keep: Sequence[int] = ()) -> Waypoints:
    """Waypoints of a valid path by the paper's criterion, timed by the robots' speeds.

    Args:
        path: (P, N, 2) a path whose every segment ``validity`` accepted.
        validity: the checker the path was planned with (its motion check decides).
        step: ``planner.waypoint_step``, the upper bound on any robot's move.
        keep: path vertex indices that must be waypoints.

    Raises:
        PlanningError: the routing of a waypoint turns out infeasible (it was checked while
            planning, so this means the solver and its cheap checks disagree).
    """
    robots = validity.mission.spec.robots
    speeds = np.array([r.max_speed for r in robots], dtype=np.float64)
    forms = resample(path, validity.resolution, step, validity.motion_ok, keep)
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
