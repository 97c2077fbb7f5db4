"""Reading a sweep file, and loading the mission of each of its points.

Stages, like the mission loader's (and through it: it is the one place core reads files):
find the file (a path, or a bundled sweep's name), YAML, the schema
(:class:`~commsnav.core.sweep.spec.SweepSpec`), the checks across fields
(:func:`check_sweep`), the base mission's path, the points. :func:`load_point` loads a
point's mission with its parameters as overrides, before validation, so a value the mission
cannot take is reported at ``parameters.KEY`` of the sweep file, with the mission's own
message.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from commsnav.core.errors import MissionError
from commsnav.core.mission import Mission
from commsnav.core.mission.loader import (
    MissionFiles,
    collect_mission,
    read_yaml,
    resolve_mission,
    resolve_sweep,
    validate,
)
from commsnav.core.mission.overrides import OverrideError, format_key_path, overrides_at, parse_key_path
from commsnav.core.sweep.design import SweepPoint, grid_size, sweep_points
from commsnav.core.sweep.spec import MAX_POINTS, ParameterRange, SweepSpec


@dataclass(frozen=True, eq=False)
class Sweep:
    """A loaded, checked sweep file.

    Attributes:
        spec: the validated file content.
        path: the sweep file.
        mission: the base mission's file.
        points: every point, in order.
    """

    spec: SweepSpec
    path: Path
    mission: Path
    points: tuple[SweepPoint, ...]

    @property
    def name(self) -> str:
        """The sweep's name (the file's stem when it has none)."""
        return self.spec.name or self.path.stem


def load_sweep(name_or_path: str | Path) -> Sweep:
    """Load and check a sweep file and find its base mission.

    Raises:
        MissionError: the file, the key path and what was expected.
    """
    path = resolve_sweep(name_or_path)
    spec: SweepSpec = validate(SweepSpec, read_yaml(path), path)
    check_sweep(spec, path)
    try:
        mission = resolve_mission(spec.mission, base=path)
    except MissionError as exc:
        raise MissionError(path, "mission", f"{spec.mission}: {exc.detail}") from None
    return Sweep(spec, path, mission, tuple(sweep_points(spec)))


def check_sweep(spec: SweepSpec, path: Path) -> None:
    """Raise MissionError for the first problem across fields of a sweep file."""
    seen: dict[str, str] = {}
    for key, choice in spec.parameters.items():
        where = f"parameters.{key}"
        try:
            canonical = format_key_path(parse_key_path(key))
        except OverrideError as exc:
            raise MissionError(path, where, exc.detail) from None
        if canonical in seen:
            raise MissionError(path, where, f"names the same value as '{seen[canonical]}'")
        seen[canonical] = key
        if isinstance(choice, ParameterRange):
            if spec.design == "grid":
                raise MissionError(path, where, "a grid needs a list of values (ranges are for "
                                   "design: random)")
            if not choice.low < choice.high:
                raise MissionError(path, where, f"expected low < high, got {choice.low} and {choice.high}")
            if choice.log and choice.low <= 0:
                raise MissionError(path, where, f"log: true needs low > 0, got {choice.low}")
        elif not choice:
            raise MissionError(path, where, "expected at least one value")
    if spec.design == "random" and spec.samples is None:
        raise MissionError(path, "samples", "required with design: random (how many points to draw)")
    if spec.design == "grid" and spec.samples is not None:
        raise MissionError(path, "samples", "only for design: random (a grid has one point per combination)")
    points = (grid_size(spec) if spec.design == "grid" else spec.samples or 0) * spec.replicates
    if points > MAX_POINTS:
        raise MissionError(path, "parameters", f"the sweep has {points} points, more than {MAX_POINTS}")
    if len(set(spec.systems)) != len(spec.systems):
        raise MissionError(path, "systems", "a system is listed twice")


def load_point(sweep: Sweep, point: SweepPoint) -> tuple[Mission, MissionFiles]:
    """The mission of a point (its parameters set before validation) and the files it needs.

    Raises:
        MissionError: at ``parameters.KEY`` of the sweep file when the mission cannot take
            the point's value for KEY (the mission's message follows); the mission's own
            error when the base mission is wrong whatever the parameters.
    """
    try:
        return collect_mission(sweep.mission, point.values)
    except MissionError as exc:
        keys = overrides_at(exc.key_path, point.values)
        if not keys:
            raise
        key = keys[0]
        raise MissionError(
            sweep.path, f"parameters.{key}", f"{point.values[key]!r} (point {point.index}): {exc}"
        ) from None
