"""Prioritised planning: the goal's movers one at a time while the others stand.

Before the joint RRT searches the movers' joint chart, the planner tries to reach the best
goal formation moving one robot at a time, in an order that lets the relays lead: the
support robots first, then the sensing robots, each group farthest goal first (metres along
the robot's route from the flows' static end), so that no robot has to pass one that has
already stopped. Each move is the straight motion when it is valid, else OMPL over that
robot's own route chart (a 2-D search, :func:`routes.route_team`), with every other robot
standing where it is: an obstacle, and a node of the routing. Every formation and motion
is checked by the same :class:`Validity` as in the joint search, so the path carries the
same guarantees. A move that finds no path within its share of the time ends the attempt
(:class:`~.rrt.SearchExhausted`); the caller then runs the joint search.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.errors import PlanningError
from commsnav.core.mission import Mission
from commsnav.core.planner import routes
from commsnav.core.planner.budget import Budget
from commsnav.core.planner.rrt import TeamChart
from commsnav.core.planner.validity import Validity

MOVE_SHARE = 0.5  # share of the attempt's time left that one robot's search may use

PlanPath = Callable[[Validity, TeamChart, FloatArray, FloatArray, Budget], FloatArray]


def priority_order(mission: Mission, regions: routes.Regions, goal: FloatArray,
                   movers: tuple[int, ...]) -> list[int]:
    """Support robots first, then sensing robots; farthest goal (from the anchor) first."""
    statics = [i for i in range(len(mission.starts)) if i not in mission.mobile]
    anchor = mission.starts[statics[0]] if statics else mission.starts[movers[0]]
    ends = [f.destination for f in mission.spec.flows]
    for d in ends:
        i = mission.index(d)
        if i in statics:
            anchor = mission.starts[i]
            break
    moving = [i for i in movers if np.linalg.norm(goal[i] - mission.starts[i]) > 1e-9]

    def far(i: int) -> float:
        route = regions.route(i, anchor, goal[i])
        return float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum())

    sensing = {mission.index(g.robot) for g in mission.spec.task.goals or []}
    return sorted(moving, key=lambda i: (i in sensing, -far(i)))


def one_at_a_time(mission: Mission, validity: Validity, regions: routes.Regions,
                  goal: FloatArray, order: list[int], budget: Budget, plan_path: PlanPath
                  ) -> tuple[FloatArray, list[Validity]]:
    """A path of formations from the starts to ``goal``, moving the robots in ``order``.

    Args:
        mission: the mission.
        validity: the team's checker (its solver is shared).
        regions: the mobile robots' regions (route charts).
        goal: (N, 2) the goal formation.
        order: the robots to move, in turn.
        budget: the attempt's time.
        plan_path: the RRT stage (:func:`~.pipeline.plan_path` with the algorithm and
            generator bound).

    Returns:
        The path (P, N, 2) and the checkers used.

    Raises:
        SearchExhausted: a robot's move was not found in its time.
        PlanningError: a robot cannot move clear of the walls.
    """
    starts = mission.starts
    team = routes.route_team(regions, starts, goal, tuple(order))
    on_chart = team.formations(team.state_of(starts)[None])[0]
    everyone = Validity(mission, solver=validity.solver, movers=tuple(order))
    checkers = [everyone]
    path = [starts]
    if np.max(np.linalg.norm(on_chart - starts, axis=1)) > 1e-9:  # clear of the walls first
        if not (everyone.motion_ok(starts, on_chart, relaxed=True)
                and everyone.formation_ok(on_chart)):
            raise PlanningError("start formation: the robots cannot move clear of the walls "
                                "(planner.clearance) with the routing intact")
        path.append(on_chart)
    current = path[-1]
    for i in order:
        target = current.copy()
        target[i] = goal[i]
        v = Validity(mission, solver=validity.solver, movers=(i,))
        checkers.append(v)
        if v.motion_ok(current, target):
            path.append(target)
        else:
            team = routes.route_team(regions, current, target, (i,))
            seg = plan_path(v, team, current, target, budget.share(MOVE_SHARE))
            path.extend(seg[1:])
        current = path[-1]
    return np.stack(path), checkers
