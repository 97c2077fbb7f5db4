"""Every bundled mission stays feasible: its start formation, and a plan for its task."""

import numpy as np
import pytest

from commsnav.core.mission.loader import bundled_missions, load_mission
from commsnav.core.mission.team import routing_spec
from commsnav.core.planner import plan_mission
from commsnav.core.routing.oracle import solve_cvxpy


@pytest.mark.parametrize("name", bundled_missions())
def test_bundled_mission_start_and_plan_are_feasible(name):
    mission = load_mission(name)
    spec = routing_spec(mission)
    mean, var = mission.channel().matrices(mission.starts)
    assert solve_cvxpy(spec, mean, var, 0.0).feasible, f"{name}: start formation infeasible"
    plan = plan_mission(mission, seed=0)
    margin = mission.spec.planner.margin
    # re-check the last waypoint formation with the oracle, independently of the planner
    final = plan.formations_array()[-1]
    mean, var = mission.channel().matrices(final)
    result = solve_cvxpy(spec, mean, var, margin)
    assert result.feasible and result.slack >= margin - 1e-6
    assert np.min(plan.slack_array()) >= margin - 1e-6
