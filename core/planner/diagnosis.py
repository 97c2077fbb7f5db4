"""Why no plan was found in time: how far the search got, and what to try."""

from __future__ import annotations

import numpy as np

from commsnav.core.errors import PlanningError
from commsnav.core.mission import Mission
from commsnav.core.planner.budget import Budget
from commsnav.core.planner.goal import GoalSearch
from commsnav.core.planner.rrt import SearchExhausted, TeamChart
from commsnav.core.planner.validity import Validity


def exhausted_error(mission: Mission, validity: Validity, team: TeamChart, goals: GoalSearch,
                    exc: SearchExhausted, budget: Budget) -> PlanningError:
    """A PlanningError saying which goals the RRT reached, how close it came, and what to try.

    The furthest formation of the search trees is the one whose goal robots have the least
    distance left to their goals together; its routing slack and binding flow are reported.
    """
    spec = mission.spec
    ends = [(mission.index(g.robot), g) for g in spec.task.goals or []]
    parts = []
    if len(exc.tree) and ends:
        forms = team.formations(exc.tree)
        left = np.stack([np.linalg.norm(forms[:, i] - np.asarray(mission.point(g.at)), axis=1)
                         for i, g in ends], axis=1)  # (V, G) metres still to go
        for k, (_, g) in enumerate(ends):
            closest = float(left[:, k].min())
            state = "reached" if closest <= g.tolerance else f"came within {closest:.1f} m of"
            parts.append(f"{g.robot} {state} its goal '{g.at}'")
        far = forms[int(np.argmin(left.sum(axis=1)))]
        r = validity.route(far)
        flows = validity.solver.spec.flows
        k = r.binding.flow if r.binding is not None else 0
        name = f"{mission.ids[flows[k].source]} -> {mission.ids[flows[k].destination]}"
        parts.append(f"routing slack at the furthest formation {r.slack:.3f} (flow {name}, "
                     f"margin {validity.margin})")
    got = "; ".join(parts) if parts else "the search did not leave the start"
    return PlanningError(
        f"no plan found within the time limit ({budget.limit:g} s, {len(exc.tree)} formations "
        f"in the search trees, {validity.stats.motions} motions checked): {got}. Try a "
        f"longer --time-limit, another --seed, a lower planner.margin (now "
        f"{spec.planner.margin}), or more support robots (the goal search used "
        f"{len(goals.movers) - len(ends)} relays)")
