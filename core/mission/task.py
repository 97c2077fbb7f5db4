"""Whether the team's task is done: goals reached, or patrol laps completed."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.mission.model import Mission


@dataclass(frozen=True)
class TaskSpecResolved:
    """The task in indices and coordinates.

    Attributes:
        robots: indices of the task robots (goal robots, or the patrol robot).
        goals: (G, 2) goal points (goals), or the patrol sequence points (patrol).
        tolerance: (G,) distance within which a point counts as reached.
        laps: number of laps (patrol), 0 for goals.
        names: names of the points (location names, or "goal 1" ...).
    """

    robots: tuple[int, ...]
    goals: FloatArray
    tolerance: FloatArray
    laps: int
    names: tuple[str, ...]

    @property
    def is_patrol(self) -> bool:
        """True for a patrol task."""
        return self.laps > 0


@dataclass(frozen=True)
class TaskProgress:
    """Progress: for goals, which are reached; for a patrol, the next point and laps done."""

    reached: tuple[bool, ...]
    next_point: int = 0
    laps_done: int = 0
    visits: tuple[tuple[float, int], ...] = ()  # (time, point index) of every patrol visit
    done_at: float = float("nan")

    @property
    def done(self) -> bool:
        """Whether the task is complete."""
        return bool(np.isfinite(self.done_at))


def resolve_task(mission: Mission) -> TaskSpecResolved:
    """The mission's task in indices and coordinates."""
    task = mission.spec.task
    if task.patrol is not None:
        p = task.patrol
        pts = np.array([mission.point(name) for name in p.sequence], dtype=np.float64)
        return TaskSpecResolved(
            (mission.index(p.robot),), pts, np.full(len(pts), p.tolerance), p.laps, tuple(p.sequence)
        )
    goals = task.goals or []
    pts = np.array([mission.point(g.at) for g in goals], dtype=np.float64)
    names = tuple(g.at if isinstance(g.at, str) else f"goal {i + 1}" for i, g in enumerate(goals))
    return TaskSpecResolved(
        tuple(mission.index(g.robot) for g in goals),
        pts,
        np.array([g.tolerance for g in goals], dtype=np.float64),
        0,
        names,
    )


def start_progress(task: TaskSpecResolved) -> TaskProgress:
    """Nothing done yet."""
    return TaskProgress(reached=tuple(False for _ in task.robots if not task.is_patrol))


def update_progress(task: TaskSpecResolved, progress: TaskProgress, t: float, x: FloatArray) -> TaskProgress:
    """Advance the task's progress with the formation ``x`` at time ``t``."""
    if progress.done:
        return progress
    if not task.is_patrol:
        dist = np.linalg.norm(x[list(task.robots)] - task.goals, axis=1)
        reached = tuple(
            bool(r or d <= tol) for r, d, tol in zip(progress.reached, dist, task.tolerance, strict=True)
        )
        done_at = t if all(reached) else float("nan")
        return replace(progress, reached=reached, done_at=done_at)
    i = progress.next_point
    robot = task.robots[0]
    if np.linalg.norm(x[robot] - task.goals[i]) > task.tolerance[i]:
        return progress
    visits = progress.visits + ((t, i),)
    nxt = (i + 1) % len(task.goals)
    laps = progress.laps_done + (1 if nxt == 0 else 0)
    done_at = t if laps >= task.laps else float("nan")
    return replace(progress, next_point=nxt, laps_done=laps, visits=visits, done_at=done_at)
