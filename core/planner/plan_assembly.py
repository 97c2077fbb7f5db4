"""The plan file's content from the planner's results (goal and patrol plans alike)."""

from __future__ import annotations

from commsnav.core.mission import Mission
from commsnav.core.planner.plan import (
    Plan,
    PlanChannel,
    PlanFlow,
    PlanMission,
    PlanPatrol,
    PlanRobot,
    PlanSettings,
    PlanStatistics,
)
from commsnav.core.planner.validity import Validity
from commsnav.core.planner.waypoints import Waypoints


def assemble(mission: Mission, validity: Validity, wps: Waypoints, stats: PlanStatistics,
             algo: str, seed: int, limit: float, patrol_block: PlanPatrol | None = None
             ) -> Plan:
    """The :class:`Plan` of a mission's waypoints, settings and statistics."""
    spec = mission.spec
    p = spec.planner
    channel = spec.channel.model_dump()
    model = str(channel.pop("model"))
    return Plan(
        mission=PlanMission(name=spec.name, digest=mission.digest),
        robots=[PlanRobot(id=r.id, role=r.role, radius=r.radius, max_speed=r.max_speed,
                          static=r.is_static) for r in spec.robots],
        channel=PlanChannel(model=model, params=channel),
        flows=[PlanFlow(source=f.source, destination=f.destination, a_min=f.a_min,
                        confidence=f.confidence) for f in spec.flows],
        planner=PlanSettings(
            algorithm="rrtstar" if algo == "rrtstar" else "rrtconnect",
            seed=seed, time_limit=limit, margin=p.margin,
            confidence=validity.solver.spec.confidence, resolution=p.resolution,
            clearance=p.clearance, safe_distance=p.safe_distance, waypoint_step=p.waypoint_step,
        ),
        times=[float(t) for t in wps.times],
        formations=[[(float(x), float(y)) for x, y in f] for f in wps.formations],
        alpha=wps.alpha.tolist(),
        slack=[float(s) for s in wps.slack],
        statistics=stats,
        patrol=patrol_block,
    )
