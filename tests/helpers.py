"""Paths shared by the tests (importable thanks to ``pythonpath = tests``)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"


def with_world(mission, *, world=None, **simulation):
    """The mission with its ``world`` section and ``simulation`` fields replaced (no file)."""
    from commsnav.core.mission import Mission
    from commsnav.core.mission.world_spec import MediumSpec, WorldSpec

    if isinstance(simulation.get("medium"), str):
        simulation["medium"] = MediumSpec(model=simulation["medium"])
    spec = mission.spec
    update = {"simulation": spec.simulation.model_copy(update=simulation)}
    if world is not None:
        update["world"] = WorldSpec(mismatch=world) if isinstance(world, str) else world
    return Mission(spec.model_copy(update=update), mission.map, mission.source, mission.digest)


def old_world(mission):
    """The mission in the simulator's world before issue 10: the ideal packet network, free
    control messages, the model's mean channel (shadowing and fast fading only)."""
    return with_world(mission, world="none", medium="ideal")
