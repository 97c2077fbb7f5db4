"""Reading a plan file written by ``commsnav plan`` and checking it fits the mission."""

from __future__ import annotations

from pathlib import Path

from commsnav.core.errors import DataError
from commsnav.core.mission import Mission
from commsnav.core.planner.plan import Plan
from commsnav.core.planner.plan_check import plan_problem
from commsnav.runlog.files import read_json


def read_plan(path: Path, mission: Mission, accept_other_digest: bool = False) -> Plan:
    """Load a plan.json and check that it is a sound plan of this mission.

    Args:
        path: the plan file (a regular file of at most ``safeio.LIMITS["plan"]`` bytes).
        mission: the loaded mission.
        accept_other_digest: accept a plan made from other mission or map bytes when robots,
            starts, flows, channel and task kind are the same (``--ignore-digest``).

    Raises:
        DataError: the file is missing, not JSON, not a plan, made for another mission, or
            not sound (see :mod:`commsnav.core.planner.plan_check`); the message says what differs.
    """
    data = read_json(path, "plan file not found", kind="plan")
    plan = Plan.from_dict(data, str(path))
    problem = plan_problem(plan, mission, accept_other_digest)
    if problem:
        raise DataError(path, 0, problem)
    return plan
