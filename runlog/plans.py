"""Reading a plan file written by ``commsnav plan`` (and checking it fits the mission)."""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from commsnav.core.errors import DataError
from commsnav.core.mission import Mission
from commsnav.core.planner.plan import Plan
from commsnav.runlog.files import read_json


def read_plan(path: Path, mission: Mission) -> Plan:
    """Load a plan.json and check that it was made for this mission's team.

    Raises:
        DataError: the file is missing, not JSON, not a plan, or for another team.
    """
    data = read_json(path, "plan file not found")
    try:
        plan = Plan.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise DataError(path, 0, f"not a commsnav plan: {where}: {first['msg']}") from None
    if plan.ids != mission.ids:
        raise DataError(
            path, 0,
            f"the plan is for robots {', '.join(plan.ids)}, the mission has {', '.join(mission.ids)}",
        )
    return plan
