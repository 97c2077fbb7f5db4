"""The one place in core that reads files: missions and maps, in stages.

1. find the file (a path, or the name of a bundled mission);
2. parse YAML safely;
3. apply overrides by key path (:mod:`.overrides`; a sweep's parameters), if any;
4. validate against the schema (unknown keys rejected, with a "did you mean" suggestion);
5. load the map the mission names (polygon YAML or ROS occupancy grid);
6. semantic checks that need the whole mission and the map;
7. freeze it all into a :class:`~commsnav.core.mission.Mission`.

The files come from the disk, or from the bytes a :class:`MissionFiles` carries
(:func:`collect_mission` keeps them, :func:`load_mission_files` loads from them with no file
system), so a mission can travel to a worker on another machine.

Every problem is raised as :class:`~commsnav.core.errors.MissionError` naming the file, the
key path and what was expected.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import yaml
from pydantic import BaseModel, ValidationError

from commsnav.core import safeio
from commsnav.core.errors import DataError, MissionError
from commsnav.core.map_clean import CleanSettings
from commsnav.core.maps import Map, keep_parts, map_from_grid, map_from_polygons, shape_of
from commsnav.core.mission.checks import check_mission
from commsnav.core.mission.model import Mission
from commsnav.core.mission.overrides import OverrideError, apply_overrides, overrides_at
from commsnav.core.mission.schema_errors import describe_validation_error, suggest
from commsnav.core.mission.spec import MissionSpec
from commsnav.core.mission.strict_yaml import parse_yaml as parse_strict_yaml

BUNDLED_MISSIONS = "commsnav.missions"
BUNDLED_SWEEPS = "sweeps"  # a folder of commsnav.missions


def bundled_missions() -> list[str]:
    """Names of the missions shipped with commsnav."""
    return _names(resources.files(BUNDLED_MISSIONS))


def bundled_sweeps() -> list[str]:
    """Names of the sweep files shipped with commsnav (``missions/sweeps/``)."""
    return _names(resources.files(BUNDLED_MISSIONS).joinpath(BUNDLED_SWEEPS))


def resolve_mission(name_or_path: str | Path, base: Path | None = None) -> Path:
    """A mission path from a path or a bundled mission's name.

    Args:
        name_or_path: a file, or the name of a bundled mission.
        base: a file that names the mission (a sweep file): a path is tried next to it first.
    """
    if base is not None and (base.parent / name_or_path).is_file():
        return base.parent / name_or_path
    return _resolve(Path(name_or_path), "mission", resources.files(BUNDLED_MISSIONS))


def resolve_sweep(name_or_path: str | Path) -> Path:
    """A sweep file's path from a path or a bundled sweep's name (e.g. ``corner-amin``)."""
    return _resolve(Path(name_or_path), "sweep", resources.files(BUNDLED_MISSIONS).joinpath(BUNDLED_SWEEPS))


def _names(root: Traversable) -> list[str]:
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def _resolve(path: Path, kind: str, root: Traversable) -> Path:
    """A file, or the bundled file of that name in ``root``.

    Anything else that exists at the path (a FIFO, a device, a directory not named like a
    bundled file) is returned for the reader to refuse with its reason.
    """
    names = _names(root)
    stem = path.name[:-5] if path.name.endswith(".yaml") else path.name
    bundled = str(path) in (stem, stem + ".yaml") and stem in names
    if path.is_file() or ((path.exists() or path.is_symlink()) and not (bundled and path.is_dir())):
        return path
    if bundled:
        return Path(str(root.joinpath(stem + ".yaml")))
    if path.parent != Path("."):
        return path  # a missing file in some directory: "file not found"
    hint = suggest(stem, names)
    raise MissionError(
        path, "", f"no such file, and no bundled {kind} of that name{hint} (bundled: {', '.join(names)})"
    )


def read_yaml(path: Path) -> dict[str, Any]:
    """Read a YAML mapping with ``yaml.safe_load``."""
    return parse_yaml(_read(_DISK, path, "file not found", "mission"), path)


def parse_yaml(raw: bytes, path: Path) -> dict[str, Any]:
    """Parse a file's bytes as a YAML mapping; ``path`` names it in errors.

    ``yaml.safe_load`` with the refusals of :mod:`.strict_yaml`: duplicate keys, deep nesting,
    alias bombs.
    """
    try:
        data = parse_strict_yaml(raw.decode("utf-8"))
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


def load_mission(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> Mission:
    """Load, validate and check a mission file and its map.

    Args:
        name_or_path: a mission file, or the name of a bundled mission.
        overrides: key path -> value, set in the file's data before validation
            (:mod:`.overrides`); a bad value is reported with its key path.
    """
    return _load(resolve_mission(name_or_path), _DISK, overrides or {})


def collect_mission(
    name_or_path: str | Path, overrides: Mapping[str, Any] | None = None
) -> tuple[Mission, MissionFiles]:
    """Load a mission like :func:`load_mission`, and keep the bytes of every file it read.

    The :class:`MissionFiles` load the same mission anywhere with :func:`load_mission_files`,
    with no file system: what a task sent to another machine carries.
    """
    recorder = _Recorder()
    path = resolve_mission(name_or_path)
    mission = _load(path, recorder, overrides or {})
    return mission, MissionFiles(str(path), dict(recorder.contents), dict(recorder.links))


def load_mission_files(files: MissionFiles, overrides: Mapping[str, Any] | None = None) -> Mission:
    """Load a mission from the bytes :func:`collect_mission` kept; reads no file."""
    return _load(Path(files.path), files, overrides or {})


def _load(path: Path, source: _Source, overrides: Mapping[str, Any]) -> Mission:
    """The stages: YAML, overrides, schema, map, checks, frozen Mission."""
    raw = _read(source, path, "file not found", "mission")
    data = parse_yaml(raw, path)
    try:
        spec: MissionSpec = _with_overrides(data, overrides, path)
        map_path = source.locate(path, spec.map)
        try:
            map_raw = source.read(map_path, "map")
        except FileNotFoundError:
            raise MissionError(path, "map", f"map file not found: {map_path}") from None
        except DataError as exc:
            raise MissionError(path, "map", f"{map_path}: {exc.detail}") from None
        the_map, map_bytes = _load_map(map_path, map_raw, source)
        check_mission(spec, the_map, path)
        anchors = [r.start for r in spec.robots] + list(the_map.locations.values())
        the_map = keep_parts(the_map, np.asarray(anchors, dtype=np.float64))
    except MissionError as exc:
        raise _blame(exc, overrides) from None
    given = json.dumps(overrides, sort_keys=True, default=str).encode() if overrides else b""
    digest = hashlib.sha256(raw + given + map_bytes).hexdigest()
    return Mission(spec=spec, map=the_map, source=str(path), digest=digest)


def _with_overrides(data: dict[str, Any], overrides: Mapping[str, Any], path: Path) -> MissionSpec:
    try:
        data = apply_overrides(data, overrides)
    except OverrideError as exc:
        raise MissionError(path, exc.key_path, exc.detail) from None
    spec: MissionSpec = validate(MissionSpec, data, path)
    return spec


def _blame(exc: MissionError, overrides: Mapping[str, Any]) -> MissionError:
    """The error, saying which overrides set the values at fault (if any did)."""
    keys = overrides_at(exc.key_path, overrides)
    if not keys:
        return exc
    given = ", ".join(f"{k} = {overrides[k]!r}" for k in keys)
    plural = "s" if len(keys) > 1 else ""
    return MissionError(exc.file, exc.key_path, f"{exc.detail} (set by the override{plural} {given})")


def load_map(path: Path) -> tuple[Map, bytes]:
    """Load a polygon map or a ROS map_server grid; return it and the bytes it came from."""
    return _load_map(path, _read(_DISK, path, "file not found", "map"), _DISK)


GRID_ONLY = ("resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode")


def _load_map(path: Path, raw: bytes, source: _Source) -> tuple[Map, bytes]:
    from commsnav.core.map_spec import GridMapSpec, PolygonMapSpec

    data = parse_yaml(raw, path)
    if "image" in data or any(k in data for k in GRID_ONLY):  # a grid map, even without its image
        grid: GridMapSpec = validate(GridMapSpec, data, path)
        image_path = source.locate(path, grid.image)
        occupancy, image_bytes = _read_occupancy(source, image_path, grid.negate, path)
        try:
            the_map = map_from_grid(
                grid.name or path.stem,
                occupancy,
                grid.resolution,
                (grid.origin[0], grid.origin[1]),
                grid.free_thresh,
                grid.locations,
                grid.note,
                CleanSettings(**grid.clean.model_dump()),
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
    if the_map.free.is_empty and the_map.grid is not None and the_map.grid.report.raw_cells:
        raise MissionError(path, "clean", (
            f"no free space is left after cleaning: the image's "
            f"{the_map.grid.report.as_dict()['raw_free_m2']:.2f} m^2 of free cells are all "
            "narrower than clean.sliver_width or in components smaller than clean.min_area"))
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


def _read_occupancy(source: _Source, image_path: Path, negate: bool, yaml_path: Path) -> tuple[Any, bytes]:
    try:
        raw = source.read(image_path, "image")
        gray = safeio.grey_image(raw, image_path)
    except FileNotFoundError:
        raise MissionError(yaml_path, "image", f"image file not found: {image_path}") from None
    except DataError as exc:
        raise MissionError(yaml_path, "image", f"{image_path}: {exc.detail}") from None
    # ROS map_server: p = (255 - v) / 255, or v / 255 when negate (field notes section 6).
    occupancy = gray / 255.0 if negate else (255.0 - gray) / 255.0
    return occupancy, raw


class _Source(Protocol):
    """Where a mission's files come from: the disk, or the bytes a task carries."""

    def locate(self, base: Path, name: str) -> Path:
        """The path that ``name`` (written in the file ``base``) refers to."""
        ...

    def read(self, path: Path, kind: str) -> bytes:
        """The bytes of a file of a kind of :data:`~commsnav.core.safeio.LIMITS`.

        Raises:
            FileNotFoundError: there is none.
            DataError: it is not a regular file, or too large for its kind, or unreadable.
        """
        ...


class _Disk:
    """The files where they are."""

    def locate(self, base: Path, name: str) -> Path:
        return (base.parent / name).resolve()

    def read(self, path: Path, kind: str) -> bytes:
        if not (os.path.exists(path) or os.path.islink(path)):
            raise FileNotFoundError(str(path))
        return safeio.read_regular(path, safeio.LIMITS[kind])


_DISK = _Disk()


def _link(base: Path, name: str) -> str:
    return f"{base}\n{name}"


class _Recorder(_Disk):
    """The disk, keeping every path located and every file read."""

    def __init__(self) -> None:
        self.contents: dict[str, bytes] = {}
        self.links: dict[str, str] = {}

    def locate(self, base: Path, name: str) -> Path:
        path = super().locate(base, name)
        self.links[_link(base, name)] = str(path)
        return path

    def read(self, path: Path, kind: str) -> bytes:
        raw = super().read(path, kind)
        self.contents[str(path)] = raw
        return raw


@dataclass(frozen=True, eq=False)
class MissionFiles:
    """A mission file and every file it refers to, as bytes: a mission that travels.

    Attributes:
        path: the mission file, as it was named where it was read (errors and run.json name it).
        contents: the bytes of every file read, by path.
        links: how each file name written in a file was located (``BASE`` newline ``NAME`` -> path).
    """

    path: str
    contents: Mapping[str, bytes]
    links: Mapping[str, str]

    def locate(self, base: Path, name: str) -> Path:
        """Where the file ``name`` written in ``base`` was found when the files were kept."""
        return Path(self.links.get(_link(base, name), str(base.parent / name)))

    def read(self, path: Path, kind: str) -> bytes:
        """The bytes kept for a path."""
        try:
            return self.contents[str(path)]
        except KeyError:
            raise FileNotFoundError(str(path)) from None


def _read(source: _Source, path: Path, missing: str, kind: str) -> bytes:
    try:
        return source.read(path, kind)
    except FileNotFoundError:
        raise MissionError(path, "", missing) from None
    except DataError as exc:
        raise MissionError(path, "", exc.detail) from None
