"""The one place in core that reads files: missions and maps, in stages.

1. find the file (a path, or the name of a bundled mission);
2. parse YAML safely and validate it against the schema (unknown keys rejected, with a
   "did you mean" suggestion);
3. load the map the mission names (polygon YAML or ROS occupancy grid);
4. semantic checks that need the whole mission and the map;
5. freeze it all into a :class:`~commsnav.core.mission.Mission`.

Every problem is raised as :class:`~commsnav.core.errors.MissionError` naming the file, the
key path and what was expected.
"""

from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import BaseModel, ValidationError

from commsnav.core import safeio
from commsnav.core.errors import DataError, MissionError
from commsnav.core.maps import Map, map_from_grid, map_from_polygons, shape_of
from commsnav.core.mission.checks import check_mission
from commsnav.core.mission.model import Mission
from commsnav.core.mission.schema_errors import describe_validation_error, suggest
from commsnav.core.mission.spec import MissionSpec
from commsnav.core.mission.strict_yaml import parse_yaml

BUNDLED_MISSIONS = "commsnav.missions"


def bundled_missions() -> list[str]:
    """Names of the missions shipped with commsnav."""
    root = resources.files(BUNDLED_MISSIONS)
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def resolve_mission(name_or_path: str | Path) -> Path:
    """A mission path from a path or a bundled mission's name."""
    path = Path(name_or_path)
    stem = path.name[:-5] if path.name.endswith(".yaml") else path.name
    bundled = str(path) in (stem, stem + ".yaml") and stem in bundled_missions()
    if path.is_file() or ((path.exists() or path.is_symlink()) and not (bundled and path.is_dir())):
        return path  # a path (a FIFO, a device ...: read_regular says what is wrong with it)
    if bundled:
        return Path(str(resources.files(BUNDLED_MISSIONS).joinpath(stem + ".yaml")))
    if path.parent != Path("."):
        return path  # a missing file in some directory: "file not found"
    hint = suggest(stem, bundled_missions())
    raise MissionError(
        path,
        "",
        f"no such file, and no bundled mission of that name{hint} (bundled: {', '.join(bundled_missions())})",
    )


def read_bytes(path: Path, kind: str, key: str = "") -> bytes:
    """A regular file of at most ``safeio.LIMITS[kind]`` bytes, as a MissionError if not.

    Raises:
        MissionError: missing, not a regular file, unreadable or too large (at ``key``).
    """
    try:
        return safeio.read_regular(path, safeio.LIMITS[kind])
    except DataError as exc:
        raise MissionError(path, key, exc.detail) from None


def read_yaml(path: Path, raw: bytes | None = None) -> dict[str, Any]:
    """Read a YAML mapping (``yaml.safe_load`` plus refusals, see :mod:`.strict_yaml`)."""
    if raw is None:
        raw = read_bytes(path, "mission")
    try:
        data = parse_yaml(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise MissionError(path, "", "not a text file (expected YAML)") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise MissionError(path, "", f"not valid YAML: {where}{problem}") from None
    if data is None:
        raise MissionError(path, "", "the file is empty (expected a YAML mapping)")
    if not isinstance(data, dict):
        raise MissionError(path, "", f"expected a YAML mapping at the top, got {type(data).__name__}")
    return data


def validate(model: type[BaseModel], data: dict[str, Any], path: Path) -> Any:
    """Validate data against a schema model, raising MissionError on the first problems."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        key_path, detail = describe_validation_error(exc, model)
        raise MissionError(path, key_path, detail) from None


def load_mission(name_or_path: str | Path) -> Mission:
    """Load, validate and check a mission file and its map."""
    path = resolve_mission(name_or_path)
    raw = read_bytes(path, "mission")
    data = read_yaml(path, raw)
    spec: MissionSpec = validate(MissionSpec, data, path)
    map_path = (path.parent / spec.map).resolve()
    try:
        map_raw = safeio.read_regular(map_path, safeio.LIMITS["map"], "map file not found")
    except DataError as exc:
        raise MissionError(path, "map", f"{map_path}: {exc.detail}") from None
    the_map, map_bytes = load_map(map_path, map_raw)
    check_mission(spec, the_map, path)
    digest = hashlib.sha256(raw + map_bytes).hexdigest()
    return Mission(spec=spec, map=the_map, source=str(path), digest=digest)


def load_map(path: Path, raw: bytes | None = None) -> tuple[Map, bytes]:
    """Load a polygon map or a ROS map_server grid; return it and the bytes it came from."""
    from commsnav.core.map_spec import GridMapSpec, PolygonMapSpec

    if raw is None:
        raw = read_bytes(path, "map")
    data = read_yaml(path, raw)
    if "image" in data:
        grid: GridMapSpec = validate(GridMapSpec, data, path)
        image_path = (path.parent / grid.image).resolve()
        occupancy, image_bytes = _read_occupancy(image_path, grid.negate, path)
        try:
            the_map = map_from_grid(
                grid.name or path.stem,
                occupancy,
                grid.resolution,
                (grid.origin[0], grid.origin[1]),
                grid.free_thresh,
                grid.locations,
                grid.note,
            )
        except ValueError as exc:
            raise MissionError(path, "image", str(exc)) from None
        raw += image_bytes
    else:
        poly: PolygonMapSpec = validate(PolygonMapSpec, data, path)
        free = [_shape(s, path, f"free[{i}]") for i, s in enumerate(poly.free)]
        obstacles = [_shape(s, path, f"obstacles[{i}]") for i, s in enumerate(poly.obstacles)]
        walls = np.array([list(w) for w in poly.walls], dtype=np.float64).reshape(-1, 4)
        try:
            the_map = map_from_polygons(
                poly.name or path.stem, free, obstacles, walls, poly.locations, poly.note
            )
        except ValueError as exc:
            raise MissionError(path, "", str(exc)) from None
    if the_map.free.is_empty:
        raise MissionError(path, "", "the map has no free space")
    for name, point in the_map.locations.items():
        if not the_map.discs_free(np.array([point]), 0.0)[0]:
            raise MissionError(path, f"locations.{name}", f"location {point} is not in free space")
    return the_map, raw


def _shape(spec: Any, path: Path, key: str) -> Any:
    try:
        return shape_of(spec)
    except ValueError as exc:
        raise MissionError(path, key, str(exc)) from None


def _read_occupancy(image_path: Path, negate: bool, yaml_path: Path) -> tuple[Any, bytes]:
    try:
        raw = safeio.read_regular(image_path, safeio.LIMITS["image"], "image file not found")
        gray = safeio.grey_image(raw, image_path)
    except DataError as exc:
        raise MissionError(yaml_path, "image", f"{image_path}: {exc.detail}") from None
    # ROS map_server: p = (255 - v) / 255, or v / 255 when negate (field notes section 6).
    occupancy = gray / 255.0 if negate else (255.0 - gray) / 255.0
    return occupancy, raw
