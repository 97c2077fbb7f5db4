"""Missions: the file's schema, its checks, the loader, and what core derives from a mission.

* :mod:`.spec`: the pydantic models of a mission file (the file format).
* :mod:`.schema_errors` and :mod:`.checks`: errors that name the file and key, semantic checks.
* :mod:`.loader`: the one place core reads files (mission YAML, maps), in stages.
* :mod:`.model`: the loaded :class:`Mission` (spec, map, ids) and its channel model.
* :mod:`.team` and :mod:`.task`: the routing problem and the task a mission poses.

The models and :class:`Mission` are re-exported here (``from commsnav.core.mission import
Mission``).
"""

from commsnav.core.mission.model import Mission, build_channel
from commsnav.core.mission.spec import (
    ChannelSpec,
    ControllerSpec,
    FailureEvent,
    FlowSpec,
    GoalSpec,
    MissionSpec,
    PatrolSpec,
    PlannerSpec,
    Point,
    PointTrigger,
    Probability,
    RobotSpec,
    RoutingOptions,
    SimulationSpec,
    StallEvent,
    TaskSpec,
    TimeTrigger,
)

__all__ = [
    "ChannelSpec",
    "ControllerSpec",
    "FailureEvent",
    "FlowSpec",
    "GoalSpec",
    "Mission",
    "MissionSpec",
    "PatrolSpec",
    "PlannerSpec",
    "Point",
    "PointTrigger",
    "Probability",
    "RobotSpec",
    "RoutingOptions",
    "SimulationSpec",
    "StallEvent",
    "TaskSpec",
    "TimeTrigger",
    "build_channel",
]
