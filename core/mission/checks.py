"""Semantic checks of a mission against itself and its map."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from commsnav.core.errors import MissionError
from commsnav.core.maps import Map
from commsnav.core.metrics import flow_label
from commsnav.core.mission.schema_errors import suggest
from commsnav.core.mission.spec import MissionSpec, Point


def check_mission(spec: MissionSpec, the_map: Map, path: Path) -> None:
    """Raise MissionError for the first semantic problem of a mission.

    Checks: unique robot ids, at least one access point, flows between existing and distinct
    robots and no flow twice (nor two flows with the same log label), starts in free space
    and not overlapping, task robots exist and can move, goals
    and locations exist and lie in free space, events name existing robots and places, a
    controller round is a whole number of motion steps.
    """
    check_controller_rate(spec, path)
    ids = [r.id for r in spec.robots]
    by_id = {r.id: r for r in spec.robots}
    seen: dict[str, int] = {}
    for i, rid in enumerate(ids):
        if rid in seen:
            raise MissionError(path, f"robots[{i}].id", f"duplicate id '{rid}' (also robots[{seen[rid]}])")
        seen[rid] = i
    if not any(r.role == "access_point" for r in spec.robots):
        raise MissionError(path, "robots", "expected at least one robot with role 'access_point'")

    def robot(key: str, rid: str) -> None:
        if rid not in by_id:
            known = ", ".join(ids)
            raise MissionError(path, key, f"unknown robot '{rid}'{suggest(rid, ids)} (robots: {known})")

    labels: dict[str, int] = {}
    for k, flow in enumerate(spec.flows):
        robot(f"flows[{k}].source", flow.source)
        robot(f"flows[{k}].destination", flow.destination)
        if flow.source == flow.destination:
            raise MissionError(path, f"flows[{k}]", "source and destination must differ")
        label = flow_label(flow.source, flow.destination)
        if label in labels:
            first = spec.flows[labels[label]]
            same = (first.source, first.destination) == (flow.source, flow.destination)
            raise MissionError(
                path, f"flows[{k}]",
                f"duplicate flow {flow.source} -> {flow.destination} (also flows[{labels[label]}])" if same
                else f"flows {first.source} -> {first.destination} (flows[{labels[label]}]) and "
                f"{flow.source} -> {flow.destination} share the log label '{label}': rename a robot",
            )
        labels[label] = k
        frame = spec.simulation.medium.max_payload
        window = spec.simulation.window
        if flow.load_fps != "saturate" and flow.load_fps * window < 1.0:
            raise MissionError(
                path, f"flows[{k}].load_fps",
                f"{flow.load_fps:g} frames/s offers no whole frame in the {window:g} s rate window: expected "
                f"load_fps x simulation.window >= 1 (at least {1.0 / window:g} frames/s, or a longer window)",
            )
        if flow.payload_bytes is not None and flow.payload_bytes > frame:
            raise MissionError(
                path, f"flows[{k}].payload_bytes",
                f"{flow.payload_bytes} data bytes do not fit in one radio frame: expected at most "
                f"simulation.medium.max_payload = {frame}",
            )

    starts = np.array([r.start for r in spec.robots], dtype=np.float64)
    for i, r in enumerate(spec.robots):
        if not the_map.discs_free(starts[i : i + 1], r.radius)[0]:
            raise MissionError(
                path,
                f"robots[{i}].start",
                f"start {tuple(r.start)} is not in free space: a disc of radius {r.radius} m must fit "
                f"(map bounds {tuple(round(b, 2) for b in the_map.bounds)})",
            )
    for i in range(len(spec.robots)):
        for j in range(i + 1, len(spec.robots)):
            gap = float(np.linalg.norm(starts[i] - starts[j]))
            need = spec.robots[i].radius + spec.robots[j].radius
            if gap < need:
                raise MissionError(
                    path,
                    f"robots[{j}].start",
                    f"overlaps robot '{ids[i]}': centres {gap:.2f} m apart, need at least {need:.2f} m",
                )

    def place(key: str, where: Point | str, radius: float) -> None:
        if isinstance(where, str):
            if where not in the_map.locations:
                names = sorted(the_map.locations)
                raise MissionError(
                    path,
                    key,
                    f"unknown location '{where}'{suggest(where, names)} "
                    f"(map locations: {', '.join(names) or 'none'})",
                )
            point = the_map.locations[where]
        else:
            point = (float(where[0]), float(where[1]))
        if not the_map.discs_free(np.array([point]), radius)[0]:
            raise MissionError(
                path, key, f"{tuple(point)} is not in free space for a robot of radius {radius} m"
            )

    def task_robot(key: str, rid: str) -> float:
        robot(key, rid)
        if by_id[rid].is_static:
            raise MissionError(path, key, f"robot '{rid}' is static and cannot carry out a task")
        return float(by_id[rid].radius)

    if spec.task.goals is not None:
        first_goal: dict[str, int] = {}
        for g, goal in enumerate(spec.task.goals):
            radius = task_robot(f"task.goals[{g}].robot", goal.robot)
            if goal.robot in first_goal:  # a robot ends in one place: one goal each
                raise MissionError(path, f"task.goals[{g}].robot", f"robot '{goal.robot}' has a goal "
                                   f"already (task.goals[{first_goal[goal.robot]}]); one goal each")
            first_goal[goal.robot] = g
            place(f"task.goals[{g}].at", goal.at, radius)
    if spec.task.patrol is not None:
        patrol = spec.task.patrol
        radius = task_robot("task.patrol.robot", patrol.robot)
        for s, name in enumerate(patrol.sequence):
            place(f"task.patrol.sequence[{s}]", name, radius)

    for e, event in enumerate(spec.simulation.events):
        robot(f"simulation.events[{e}].robot", event.robot)
        trigger = event.trigger
        if hasattr(trigger, "at_point"):
            place(f"simulation.events[{e}].trigger.at_point", trigger.at_point, 0.0)


ROUND_TOL = 1e-9  # relative: a controller period this close to whole motion steps is whole


def check_controller_rate(spec: MissionSpec, path: Path) -> None:
    """Raise MissionError unless a controller round is a whole number of motion steps.

    The simulator runs a round every ``1 / (controller.rate_hz * simulation.dt)`` motion steps
    and cannot run one between two steps, so a rate it would round is refused, naming the
    nearest rates it honours exactly (``1 / (k * dt)`` for whole k).
    """
    dt = spec.simulation.dt
    steps = 1.0 / (spec.controller.rate_hz * dt)
    k = round(steps)
    if k >= 1 and abs(steps - k) <= ROUND_TOL * steps:
        return
    near = sorted({max(1, int(np.floor(steps))), int(np.ceil(steps))})
    rates = " or ".join(f"{1.0 / (n * dt):.6g} Hz ({n} step{'s' if n > 1 else ''})" for n in near)
    raise MissionError(
        path, "controller.rate_hz",
        f"{spec.controller.rate_hz:g} Hz is {steps:.4g} motion steps of simulation.dt = {dt:g} s per "
        f"round; a round is a whole number of steps: give {rates}",
    )
