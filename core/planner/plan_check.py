"""Is a plan fit to run on this mission? Checked before ``simulate --plan`` or ``deploy --plan``.

A plan file may come from another machine, another version of the mission, or be edited by
hand. Before it is used it must be the plan of this mission, and be a plan at all:

* made for this mission: the digest of the mission and map files matches; or, when the user
  accepts another digest, every field that decides what the robots do matches (robots,
  starts, flows, channel, the kind of task);
* sound in itself: times finite, starting at 0 and increasing; every formation finite, every
  robot's disc in free space at every waypoint and along every move, robots apart, static
  robots at their starts; routing shares in [0, 1] with every robot's shares summing to at
  most 1;
* complete: every goal robot ends within its goal's tolerance, and a patrol robot's route
  comes within the patrol's tolerance of every location of the sequence.
"""

from __future__ import annotations

import numpy as np

from commsnav.core.mission import Mission
from commsnav.core.planner.plan import Plan

SHARE_TOL = 1e-6  # solver round-off in a robot's summed shares
POSITION_TOL = 1e-6  # m, for starts and static robots
MAX_PLAN_SECONDS = 1.0e7


def plan_problem(plan: Plan, mission: Mission, accept_other_digest: bool = False) -> str | None:
    """The first reason the plan cannot be run on the mission, or None when it can.

    Args:
        plan: the plan read from a file.
        mission: the loaded mission.
        accept_other_digest: when the digests differ, compare the fields that matter instead
            of refusing.
    """
    if plan.ids != mission.ids:
        return f"the plan is for robots {', '.join(plan.ids)}, the mission has {', '.join(mission.ids)}"
    if plan.mission.digest != mission.digest:
        if not accept_other_digest:
            return (
                f"the plan was made for mission '{plan.mission.name}' with digest "
                f"{plan.mission.digest[:12]}, this mission '{mission.name}' has digest "
                f"{mission.digest[:12]} (its mission or map file changed): plan again, or accept "
                "the plan with --ignore-digest if robots, starts, flows and channel are the same"
            )
        problem = _fields_differ(plan, mission)
        if problem:
            return f"the plan does not fit this mission: {problem}"
    return _unsound(plan, mission)


def _fields_differ(plan: Plan, mission: Mission) -> str | None:
    """The first field that matters and differs between the plan and the mission."""
    spec = mission.spec
    for r, m in zip(plan.robots, spec.robots, strict=True):
        for name, ours, theirs in (("role", r.role, m.role), ("radius", r.radius, m.radius),
                                   ("max_speed", r.max_speed, m.max_speed),
                                   ("static", r.static, m.is_static)):
            if ours != theirs:
                return f"robot '{r.id}': {name} is {ours} in the plan, {theirs} in the mission"
    start = np.asarray(plan.formations[0], dtype=np.float64)
    moved = np.linalg.norm(start - mission.starts, axis=1)
    for i in np.flatnonzero(~(moved <= POSITION_TOL)).tolist():
        return (f"robot '{mission.ids[i]}' starts at {tuple(start[i].tolist())} in the plan, "
                f"{tuple(mission.starts[i].tolist())} in the mission")
    if len(plan.flows) != len(spec.flows):
        return f"{len(plan.flows)} flows in the plan, {len(spec.flows)} in the mission"
    for k, (f, g) in enumerate(zip(plan.flows, spec.flows, strict=True)):
        if (f.source, f.destination, f.a_min, f.confidence) != (g.source, g.destination, g.a_min,
                                                                  g.confidence):
            return (f"flows[{k}] is {f.source} -> {f.destination} (a_min {f.a_min}, confidence "
                    f"{f.confidence}) in the plan, {g.source} -> {g.destination} (a_min {g.a_min}, "
                    f"confidence {g.confidence}) in the mission")
    channel = spec.channel.model_dump()
    if plan.channel.model != channel.pop("model"):
        return f"channel model {plan.channel.model} in the plan, {spec.channel.model} in the mission"
    for key, value in channel.items():
        if plan.channel.params.get(key) != value:
            return f"channel.{key} is {plan.channel.params.get(key)} in the plan, {value} in the mission"
    if (plan.patrol is None) != (spec.task.patrol is None):
        return "a patrol plan for a goal mission" if plan.patrol else "a goal plan for a patrol mission"
    return None


def _unsound(plan: Plan, mission: Mission) -> str | None:
    """The first way the plan is not a plan a robot can follow here."""
    times = plan.times_array()
    forms = plan.formations_array()
    alpha = plan.alpha_array()
    for name, values in (("times", times), ("formations", forms), ("alpha", alpha),
                         ("slack", plan.slack_array())):
        if not np.all(np.isfinite(values)):
            return f"{name} holds a value that is not a finite number"
    if times[0] != 0.0 or np.any(np.diff(times) <= 0.0) or times[-1] > MAX_PLAN_SECONDS:
        return f"times must start at 0 and increase, up to {MAX_PLAN_SECONDS:.0e} s"
    if np.any(alpha < 0.0) or np.any(alpha > 1.0 + SHARE_TOL):
        return "alpha holds a routing share outside [0, 1]"
    shares = alpha.reshape(alpha.shape[0], alpha.shape[1], -1).sum(axis=2)
    if np.any(shares > 1.0 + SHARE_TOL):
        at, robot = (int(v) for v in np.unravel_index(int(np.argmax(shares)), shares.shape))
        return (f"robot '{mission.ids[robot]}' is given routing shares summing to "
                f"{shares[at, robot]:.4f} > 1 at waypoint {at}")
    radii = np.array([r.radius for r in mission.spec.robots])
    for i, r in enumerate(mission.spec.robots):
        path = forms[:, i]
        if r.is_static and np.any(np.linalg.norm(path - mission.starts[i], axis=1) > POSITION_TOL):
            return f"robot '{r.id}' is static but moves in the plan"
        free = mission.map.discs_free(path, r.radius)
        if not free.all():
            w = int(np.flatnonzero(~free)[0])
            return (f"waypoint {w} of robot '{r.id}' at {tuple(np.round(path[w], 3).tolist())} is not in "
                    f"free space for its radius {r.radius} m")
        for w in range(len(path) - 1):
            if not mission.map.segment_free(path[w], path[w + 1], r.radius):
                return (f"robot '{r.id}' would leave free space moving from waypoint {w} to {w + 1} "
                        f"({tuple(np.round(path[w], 3).tolist())} -> "
                        f"{tuple(np.round(path[w + 1], 3).tolist())})")
    gaps = np.linalg.norm(forms[:, :, None, :] - forms[:, None, :, :], axis=-1)
    need = radii[:, None] + radii[None, :] - POSITION_TOL
    diagonal = np.arange(len(radii))
    gaps[:, diagonal, diagonal] = np.inf
    close = gaps < need[None]
    if close.any():
        w, i, j = (int(v) for v in np.argwhere(close)[0])
        return (f"robots '{mission.ids[i]}' and '{mission.ids[j]}' overlap at waypoint {w} "
                f"({gaps[w, i, j]:.3f} m apart, their radii add up to {radii[i] + radii[j]:.3f} m)")
    return _task_undone(forms, mission)


def _task_undone(forms: np.ndarray, mission: Mission) -> str | None:
    """How the plan fails the mission's task, or None when it completes it.

    A goal robot must end within its goal's tolerance; a patrol robot's route (straight moves
    between its waypoints) must come within the patrol's tolerance of every location.
    """
    task = mission.spec.task
    index = {rid: i for i, rid in enumerate(mission.ids)}
    for g, goal in enumerate(task.goals or []):
        end = forms[-1, index[goal.robot]]
        miss = float(np.linalg.norm(end - np.asarray(mission.point(goal.at))))
        if not miss <= goal.tolerance:
            return (f"robot '{goal.robot}' ends {miss:.3f} m from task.goals[{g}] {goal.at!r}, "
                    f"outside its tolerance {goal.tolerance} m (short by {miss - goal.tolerance:.3f} m): "
                    "the plan does not complete the task")
    if task.patrol is not None:
        route = forms[:, index[task.patrol.robot]]
        for s, name in enumerate(task.patrol.sequence):
            miss = _distance_to_route(np.asarray(mission.point(name)), route)
            if not miss <= task.patrol.tolerance:
                return (f"robot '{task.patrol.robot}' passes no nearer than {miss:.3f} m to "
                        f"task.patrol.sequence[{s}] '{name}', outside the tolerance "
                        f"{task.patrol.tolerance} m: the plan does not complete the patrol")
    return None


def _distance_to_route(point: np.ndarray, route: np.ndarray) -> float:
    """Distance from a point to a piecewise-straight route of waypoints (N, 2)."""
    if len(route) == 1:
        return float(np.linalg.norm(point - route[0]))
    a, b = route[:-1], route[1:]
    ab = b - a
    length2 = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.where(length2 > 0.0, length2, 1.0), 0.0, 1.0)
    nearest = a + t[:, None] * ab
    return float(np.min(np.linalg.norm(nearest - point, axis=1)))
