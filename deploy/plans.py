"""Each robot's part of a plan, and the schedule its controller runs from it."""

from __future__ import annotations

from typing import Any

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.control.configs import WaypointSchedule
from commsnav.core.mission import Mission
from commsnav.deploy.wire import RobotPlan


def own_schedule(mission: Mission, index: int, plan: RobotPlan) -> WaypointSchedule:
    """A schedule whose column ``index`` is this robot's plan (the controller reads only its own)."""
    w, n, k = len(plan.times), len(mission.ids), len(mission.spec.flows)
    formations = np.broadcast_to(mission.starts, (w, n, 2)).copy()
    formations[:, index] = plan.waypoints
    return WaypointSchedule(np.asarray(plan.times, dtype=np.float64), formations, np.zeros((w, n, n, k)))


def robot_plans(times: FloatArray, formations: FloatArray) -> list[RobotPlan]:
    """Every robot's part of a plan (times (W,), formations (W, N, 2))."""
    return [
        RobotPlan(
            np.asarray(times, dtype=np.float64).copy(), np.asarray(formations[:, i], dtype=np.float64).copy()
        )
        for i in range(formations.shape[1])
    ]


def plan_of(plan: Any, index: int) -> RobotPlan:
    """Robot ``index``'s part of a :class:`~commsnav.core.planner.plan.Plan`."""
    return robot_plans(plan.times_array(), plan.formations_array())[index]

