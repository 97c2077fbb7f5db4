"""The global planner (outer loop, paper sections 3.1 and 3.3): RRT over the team's formations.

:func:`plan_mission` (:mod:`.pipeline`) is the whole pipeline: check the start formation and
that every goal is reachable, search goal formations (:mod:`.goal`), give every moving robot
a route chart (:mod:`.routes`), plan with OMPL over their joint chart (:mod:`.rrt`) with every
formation and motion checked by :mod:`.validity`, shortcut the path, and turn it into timed
waypoints with the routing at each (:mod:`.waypoints`). The result is a frozen
:class:`~.plan.Plan`, the content of ``plan.json``. A patrol task goes through :mod:`.patrol`
instead (support stations, deployment, laps; same Plan format). Time comes from a
:class:`~.budget.Budget` whose clock is passed in.

Pure: no printing, no files, randomness only from the generator or seed passed in.

The names of :mod:`.budget` and :mod:`.plan` are imported here; the pipeline's are loaded on
first access (``from commsnav.core.planner import plan_mission`` works), so code that reads a
:class:`~.plan.Plan` only, such as a robot's onboard agent, loads neither the search nor OMPL.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from commsnav.core.planner.budget import Budget, Clock
from commsnav.core.planner.plan import Plan, PlanStatistics, plan_schema

if TYPE_CHECKING:
    from commsnav.core.planner.pipeline import Progress, ProgressFn, plan_mission

_PIPELINE_NAMES = frozenset({"Progress", "ProgressFn", "plan_mission"})

__all__ = ["Budget", "Clock", "Plan", "PlanStatistics", "Progress", "ProgressFn",
           "plan_mission", "plan_schema"]


def __getattr__(name: str) -> Any:
    """Load the pipeline's names on first use (PEP 562)."""
    if name in _PIPELINE_NAMES:
        return getattr(importlib.import_module("commsnav.core.planner.pipeline"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
