"""A loaded mission with its world sections replaced, for comparisons (no file is written).

:func:`old_world` is the simulator as it was before the shared medium: the ideal packet
network, control messages on the free side channel, the model's mean channel (shadowing and
fast fading only). The benchmarks run it beside the default world; tests pin old behaviour
to it.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from commsnav.core.mission.model import Mission
from commsnav.core.mission.world_spec import MediumSpec, WorldSpec


def with_world(mission: Mission, *, world: WorldSpec | str | None = None, **simulation: Any) -> Mission:
    """The mission with its ``world`` section and some ``simulation`` fields replaced.

    Args:
        mission: a loaded mission.
        world: a new ``world`` section, or just its ``mismatch`` ("none", "gaussian").
        **simulation: fields of ``simulation`` to replace; ``medium`` may be "ideal"/"shared".

    Returns:
        The same mission (map, source, digest) with the new sections, validated.
    """
    if isinstance(simulation.get("medium"), str):
        simulation["medium"] = MediumSpec(model=simulation["medium"])
    spec = mission.spec
    data = spec.model_dump()
    fields = {k: v.model_dump() if isinstance(v, BaseModel) else v for k, v in simulation.items()}
    data["simulation"] = {**data["simulation"], **fields}
    if world is not None:
        section = world if isinstance(world, WorldSpec) else WorldSpec.model_validate({"mismatch": world})
        data["world"] = section.model_dump()
    return Mission(type(spec).model_validate(data), mission.map, mission.source, mission.digest)


def with_channel(mission: Mission, **fields: Any) -> Mission:
    """The mission with some fields of its ``channel`` section replaced (e.g. ``l0_dbm``)."""
    return with_section(mission, "channel", **fields)


def with_centralized(mission: Mission, **fields: Any) -> Mission:
    """The mission with some fields of its ``centralized`` section replaced (e.g. ``routing``)."""
    return with_section(mission, "centralized", **fields)


def with_section(mission: Mission, section: str, **fields: Any) -> Mission:
    """The mission with some fields of one top-level section replaced (validated again)."""
    data = mission.spec.model_dump()
    data[section] = {**data[section], **fields}
    return Mission(type(mission.spec).model_validate(data), mission.map, mission.source, mission.digest)


def with_load(mission: Mission, load_fps: float | str) -> Mission:
    """The mission with every flow's ``load_fps`` replaced (e.g. ``"saturate"``: backlogged sources)."""
    data = mission.spec.model_dump()
    data["flows"] = [{**f, "load_fps": load_fps} for f in data["flows"]]
    return Mission(type(mission.spec).model_validate(data), mission.map, mission.source, mission.digest)


def old_world(mission: Mission) -> Mission:
    """The mission in the simulator's world before the shared medium (see the module docstring)."""
    return with_world(mission, world="none", medium="ideal")
