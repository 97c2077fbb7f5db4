"""Schemas of the two map file formats (see ``docs/maps.md``)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import ConfigDict, Discriminator, Field, Tag, model_validator

from commsnav.core.strict_model import NumbersModel

# Every number is finite and bounded (see docs/maps.md); lists are bounded so that building
# the free space stays within seconds.
COORDINATE_LIMIT = 1.0e5
Coordinate = Annotated[float, Field(ge=-COORDINATE_LIMIT, le=COORDINATE_LIMIT)]
Point = tuple[Coordinate, Coordinate]


def _shape_kind(value: Any) -> str:
    """A shape is a polygon when its first item is a point (a list), else a box of 4 numbers."""
    first = value[0] if isinstance(value, list | tuple) and value else None
    return "polygon" if isinstance(first, list | tuple) else "box"


# one kind per shape, told by its first item, so an error is reported in that kind's terms
Shape = Annotated[
    Annotated[Annotated[list[Coordinate], Field(min_length=4, max_length=4)], Tag("box")]
    | Annotated[Annotated[list[Point], Field(min_length=3, max_length=10_000)], Tag("polygon")],
    Discriminator(_shape_kind),
]
LocationName = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[^\x00-\x1f\x7f]+$")]
Locations = Annotated[dict[LocationName, Point], Field(max_length=1000)]
Text = Annotated[str, Field(max_length=2000)]


class _Strict(NumbersModel):  # numeric fields refuse booleans
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class PolygonMapSpec(_Strict):
    """A map given as polygons: free regions, solid obstacles and thin walls."""

    name: Text = ""
    note: Text = Field(default="", description="Free text, e.g. how approximate the geometry is.")
    free: list[Shape] = Field(
        min_length=1,
        max_length=1000,
        description="Regions unioned into free space: [xmin, ymin, xmax, ymax] or [[x, y], ...].",
    )
    obstacles: list[Shape] = Field(
        default_factory=list, max_length=5000, description="Solid regions removed."
    )
    walls: list[tuple[Coordinate, Coordinate, Coordinate, Coordinate]] = Field(
        default_factory=list,
        max_length=5000,
        description="Thin walls [x1, y1, x2, y2]: block motion, attenuate radio.",
    )
    locations: Locations = Field(default_factory=dict, description="Named points.")


class CleanSpec(_Strict):
    """How a grid map is cleaned on load (docs/maps.md, "Cleaning")."""

    enabled: bool = Field(default=True, description="Clean at all (false: the raw free cells).")
    sliver_width: float = Field(
        default=0.3, ge=0.0, le=10.0,
        description="m; free parts narrower than this are removed (laser-ray slivers)."
    )
    min_area: float = Field(
        default=0.2, ge=0.0, le=1.0e4,
        description="m^2; free components smaller than this are dropped (islands, specks)."
    )
    simplify: float = Field(
        default=0.0, ge=0.0, le=100.0,
        description="m; simplification tolerance of the free polygon, at most the resolution "
        "(0: the exact cells; > 0 erodes one cell first, see docs/maps.md).",
    )


class GridMapSpec(_Strict):
    """A ROS map_server occupancy grid YAML (plus optional name, note and locations)."""

    image: str = Field(
        min_length=1, max_length=4096, pattern=r"^[^\x00-\x1f\x7f]+$",
        description="PGM or PNG file, relative to this YAML.",
    )
    resolution: float = Field(ge=0.001, le=100.0, description="Metres per pixel.")
    origin: tuple[Coordinate, Coordinate, float] = Field(description="[x, y, yaw] of the lower-left pixel.")
    negate: bool = False
    occupied_thresh: float = Field(default=0.65, gt=0.0, le=1.0)
    free_thresh: float = Field(default=0.196, ge=0.0, lt=1.0)
    mode: Literal["trinary", "scale"] = "trinary"
    name: Text = ""
    note: Text = ""
    locations: Locations = Field(default_factory=dict, description="Named points.")
    clean: CleanSpec = Field(default_factory=CleanSpec, description="Cleaning on load.")

    @model_validator(mode="after")
    def _thresholds(self) -> GridMapSpec:
        if self.free_thresh >= self.occupied_thresh:
            raise ValueError("free_thresh must be below occupied_thresh")
        if self.origin[2] != 0.0:
            raise ValueError("a rotated origin (yaw != 0) is not supported")
        return self
