"""The centralized baseline (paper section 3.1): synchronised waypoints from a coordinator.

A coordinator that sees every robot sends each one its current waypoint and routing row; it
publishes the next set only when every robot has reached its current one. The robot side is
a controller with the same signature as the hybrid one, ``step(state, t, pose, inbox)``, fed
by the coordinator's command instead of its neighbours' messages: it drives straight to the
commanded waypoint at its top speed (the planner checked those straight segments) and uses
the planner's routing for the waypoint formation nearest to where the team is.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.control.messages import CoordinatorCommand

__all__ = [
    "CentralPlan",
    "CentralRobotState",
    "CoordinatorCommand",
    "CoordinatorState",
    "central_initial",
    "central_step",
    "coordinator_step",
]


@dataclass(frozen=True)
class CentralPlan:
    """The plan as the coordinator uses it: formations and routing per waypoint."""

    formations: FloatArray  # (W, N, 2)
    alphas: FloatArray  # (W, N, N, K)


@dataclass(frozen=True)
class CoordinatorState:
    """The coordinator's memory: the waypoint every robot is heading to."""

    waypoint: int = 0


def coordinator_step(
    plan: CentralPlan, state: CoordinatorState, positions: FloatArray, delta: float
) -> tuple[CoordinatorState, list[CoordinatorCommand]]:
    """One round of global coordination.

    Args:
        plan: the planned formations and routing.
        state: the coordinator's memory.
        positions: (N, 2) where the robots are (the coordinator sees all of them).
        delta: a waypoint is reached within this distance.

    Returns:
        The new state and one command per robot.
    """
    w = state.waypoint
    last = plan.formations.shape[0] - 1
    if w < last and np.all(np.linalg.norm(positions - plan.formations[w], axis=1) <= delta):
        w += 1  # every robot reached waypoint w: publish the next set
    # Routing of the planned formation nearest to the current one (the previous or next).
    candidates = [max(w - 1, 0), w]
    gaps = [float(np.linalg.norm(positions - plan.formations[c])) for c in candidates]
    nearest = candidates[int(np.argmin(gaps))]
    alpha = plan.alphas[nearest]
    commands = [
        CoordinatorCommand(
            i, w, plan.formations[w, i].copy(), plan.formations[max(w - 1, 0), i].copy(), alpha[i].copy()
        )
        for i in range(positions.shape[0])
    ]
    return CoordinatorState(w), commands


@dataclass(frozen=True)
class CentralRobotState:
    """A robot's memory under the centralized system: its last command."""

    waypoint: int
    target: FloatArray
    previous: FloatArray
    alpha: FloatArray


def central_initial(index: int, start: FloatArray, n: int, k: int) -> CentralRobotState:
    """Before the first command: hold position, route nothing."""
    here = np.asarray(start, dtype=np.float64).copy()
    return CentralRobotState(0, here, here.copy(), np.zeros((n, k)))


def central_step(
    state: CentralRobotState,
    t: float,
    pose: FloatArray,
    inbox: Sequence[CoordinatorCommand],
    max_speed: float,
    gain: float = 2.0,
    lookahead: float = 0.3,
) -> tuple[CentralRobotState, FloatArray, None]:
    """Follow the planned segment to the commanded waypoint; route as commanded.

    The robot steers to a carrot ``lookahead`` metres ahead of its projection on the segment
    from the previous waypoint to the target, so it stays on the straight motion the planner
    checked rather than cutting a corner from wherever it reached the previous waypoint.

    Returns:
        The new state, the velocity command (2,) and no broadcast.
    """
    for cmd in inbox:
        state = replace(
            state, waypoint=cmd.waypoint, target=cmd.target, previous=cmd.previous, alpha=cmd.alpha
        )
    seg = state.target - state.previous
    length = float(np.linalg.norm(seg))
    carrot = state.target
    if length > 1e-9:
        along = float(np.clip((pose - state.previous) @ seg / length, 0.0, length))
        carrot = state.previous + seg * min(1.0, (along + lookahead) / length)
    error = carrot - pose
    velocity = gain * error
    speed = float(np.linalg.norm(velocity))
    if speed > max_speed:
        velocity = velocity * (max_speed / speed)
    return state, velocity, None
