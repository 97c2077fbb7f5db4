"""A seeded generator of buildings and missions for the planner suite (issue 12).

A building is a corridor *spine* running east from a start room, with 1-3 *features* along
it: T-junctions (a branch up or down), crossings (both), loops (two branches joined by a top
corridor), rooms behind 1 m doors, and dead ends (short stubs). Every corridor has a
centreline; the centrelines form a graph whose nodes are the junctions, corners, room
centres and the ends of branches (named locations).

A mission puts an access point and 3-8 mobile robots in the start room (a 1.2 m grid, like
the bundled missions), gives 1-3 sensing robots goals at distinct locations (preferring
different branches), one flow from each sensing robot to the access point, and at least as
many support robots as the *witness* needs: the team size is drawn uniformly between that
need (at least 3) and 8, so idle robots stand in the start room. A patrol mission (every
fifth instance) has one sensing robot patrol 2-3 locations instead.

The witness is constructed on the generator's own centreline graph, sharing no code with the
planner: the union of the graph's shortest paths from the access point to the goals (a
tree), relays at its corners and junctions, more relays in the middle of its longest gap
until the routing (cvxpy oracle, :func:`confirm`) meets the margin. A patrol's witness is one
such formation for every route point 1 m apart. Instances whose witness needs more than 8
mobile robots are redrawn (the draw is counted and reported). Parameters, fixed before any
planner ran on the suite (docs/plan-format.md, "Planner suite"): the levine-corner channel,
a_min = 0.4 / K for K flows, confidence 0.8, margin 0.05, robot radius 0.23 m.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import yaml
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

CHANNEL = {"model": "fink", "l0_dbm": -43.0, "path_loss_exponent": 2.52, "noise_dbm": -70.0,
           "variance": "saturating", "var_a": 0.2, "var_b": 6.0, "wall_loss_db": 6.0}
MARGIN = 0.05
CONFIDENCE = 0.8
A_TOTAL = 0.4  # a_min of each of K flows: A_TOTAL / K
MAX_MOBILE = 8
WITNESS_EXTRA = 0.01  # the witness must beat the margin by this much
KINDS = ("tee_up", "tee_down", "cross", "loop", "room_up", "room_down", "dead_end")
# Families added with the real SLAM maps: a ring corridor with rooms behind doors off it,
# deep rooms at the end of long corridors, an open-plan floor with desks and pillars.
NEW_KINDS = ("ring_rooms", "deep_room", "open_plan")
PILLAR = 0.4  # m, side of a square pillar
DESK = (1.6, 0.8)  # m
AISLE = 1.0  # m; desks and pillars keep this far from the centreline


@dataclass
class Building:
    """Rectangles of free space, the centreline graph and named locations."""

    rects: list[tuple[float, float, float, float]] = field(default_factory=list)
    nodes: list[tuple[float, float]] = field(default_factory=list)
    edges: list[tuple[int, int]] = field(default_factory=list)
    locations: dict[str, int] = field(default_factory=dict)  # name -> node
    branch: dict[str, str] = field(default_factory=dict)  # location -> feature it is in
    kinds: list[str] = field(default_factory=list)
    holes: list[tuple[float, float, float, float]] = field(default_factory=list)  # obstacles

    def node(self, x: float, y: float) -> int:
        p = (round(x, 3), round(y, 3))
        if p in self.nodes:
            return self.nodes.index(p)
        self.nodes.append(p)
        return len(self.nodes) - 1

    def link(self, a: int, b: int) -> None:
        self.edges.append((a, b))

    def point(self, name: str) -> np.ndarray:
        return np.asarray(self.nodes[self.locations[name]], dtype=float)

    def free(self) -> shapely.Geometry:
        space = shapely.union_all([shapely.box(*r) for r in self.rects])
        if self.holes:
            space = space.difference(shapely.union_all([shapely.box(*r) for r in self.holes]))
        return space


def _r(v: float) -> float:
    return round(float(v) * 10.0) / 10.0


def building(rng: np.random.Generator, family: tuple[str, ...] = KINDS) -> Building:
    """Draw a building: the start room, a spine and 1-3 features of ``family`` along it."""
    b = Building()
    w = float(rng.choice([1.8, 2.0, 2.4]))
    yc = w / 2
    kinds = [str(k) for k in rng.choice(family, size=int(rng.integers(1, 4)), replace=False)]
    b.kinds = kinds
    xs, x = [], 9.0
    for k in kinds:
        x += 0.0 if not xs else float(rng.uniform(7.5, 10.0))
        xs.append(x)
        if k in ("loop", "ring_rooms"):
            x += float(rng.uniform(6.0, 9.0))
        if k == "open_plan":
            x += 7.0
    length = _r(x + rng.uniform(4.0, 8.0))
    b.rects.append((0.0, _r(yc - 2.4), 5.0, _r(yc + 2.4)))  # the start room
    b.rects.append((0.0, 0.0, length, w))
    spine = [b.node(0.8, yc), b.node(2.5, yc), b.node(5.0, yc)]
    joints = sorted([(xx, k) for xx, k in zip(xs, kinds, strict=True)])
    marks: list[float] = []
    for xx, k in joints:
        marks.append(xx)
        if k in ("loop", "ring_rooms"):
            marks.append(xx + _loop_width(rng, b, xx))
    end = b.node(length - 1.0, yc)
    spine_x = sorted(set([5.0, *marks, length - 1.0]))
    ids = [b.node(xx, yc) for xx in spine_x]
    b.link(spine[0], spine[1])
    b.link(spine[1], spine[2])
    for u, v in zip(ids[:-1], ids[1:], strict=True):
        b.link(u, v)
    b.locations["end"] = end
    b.branch["end"] = "spine"
    for n, (xx, k) in enumerate(joints):
        _feature(rng, b, k, xx, w, n)
    return b


def _loop_width(rng: np.random.Generator, b: Building, x: float) -> float:
    width = _r(rng.uniform(6.0, 9.0))
    b.__dict__.setdefault("_loops", {})[x] = width
    return width


def _feature(rng: np.random.Generator, b: Building, kind: str, x: float, w: float, n: int
             ) -> None:
    yc = w / 2
    j = b.node(x, yc)
    h = _r(rng.uniform(6.0, 11.0))
    name = f"{kind.split('_')[0]}{n}"
    if kind in ("tee_up", "tee_down", "cross", "dead_end"):
        ups = {"tee_up": [1], "tee_down": [-1], "cross": [1, -1],
               "dead_end": [int(rng.choice([1, -1]))]}[kind]
        if kind == "dead_end":
            h = _r(rng.uniform(2.5, 4.0))
        for up in ups:
            y0, y1 = (w, w + h) if up > 0 else (-h, 0.0)
            b.rects.append((_r(x - w / 2), y0, _r(x + w / 2), y1))
            tip = b.node(x, (y1 - 1.0) if up > 0 else (y0 + 1.0))
            b.link(j, tip)
            loc = f"{name}{'n' if up > 0 else 's'}"
            b.locations[loc] = tip
            b.branch[loc] = f"{name}{'n' if up > 0 else 's'}"
    elif kind in NEW_KINDS:
        _new_feature(rng, b, kind, x, w, name)
    elif kind == "loop":
        width = b.__dict__["_loops"][x]
        x2 = x + width
        top = w + h
        b.rects.append((_r(x - w / 2), w, _r(x + w / 2), top))
        b.rects.append((_r(x2 - w / 2), w, _r(x2 + w / 2), top))
        b.rects.append((_r(x - w / 2), _r(top - w), _r(x2 + w / 2), top))
        c1, c2 = b.node(x, top - w / 2), b.node(x2, top - w / 2)
        mid = b.node(_r((x + x2) / 2), top - w / 2)
        b.link(j, c1)
        b.link(c1, mid)
        b.link(mid, c2)
        b.link(c2, b.node(x2, yc))
        b.locations[f"{name}top"] = mid
        b.branch[f"{name}top"] = name
    else:  # a room behind a 1 m door
        up = 1 if kind == "room_up" else -1
        rw, rh = _r(rng.uniform(4.0, 6.0)), _r(rng.uniform(3.5, 5.0))
        if up > 0:
            door, room = (x - 0.5, w, x + 0.5, w + 0.2), (x - rw / 2, w + 0.2, x + rw / 2,
                                                          w + 0.2 + rh)
        else:
            door, room = (x - 0.5, -0.2, x + 0.5, 0.0), (x - rw / 2, -0.2 - rh, x + rw / 2,
                                                         -0.2)
        b.rects.append(tuple(_r(v) for v in door))  # type: ignore[arg-type]
        b.rects.append(tuple(_r(v) for v in room))  # type: ignore[arg-type]
        centre = b.node(x, (room[1] + room[3]) / 2)
        corner = b.node(_r(x + up * 0.0 + (rw / 2 - 1.0) * float(rng.choice([1, -1]))),
                        (room[1] + room[3]) / 2)
        b.link(j, centre)
        b.link(centre, corner)
        b.locations[f"{name}"] = corner
        b.branch[f"{name}"] = name


def _new_feature(rng: np.random.Generator, b: Building, kind: str, x: float, w: float,
                 name: str) -> None:
    """ring_rooms, deep_room and open_plan (see NEW_KINDS)."""
    yc = w / 2
    j = b.node(x, yc)
    if kind == "ring_rooms":  # a loop whose top corridor has a room behind a door above it
        width = b.__dict__["_loops"][x]
        x2, h = x + width, _r(rng.uniform(6.0, 9.0))
        top = w + h
        b.rects.append((_r(x - w / 2), w, _r(x + w / 2), top))
        b.rects.append((_r(x2 - w / 2), w, _r(x2 + w / 2), top))
        b.rects.append((_r(x - w / 2), _r(top - w), _r(x2 + w / 2), top))
        mid_x = _r((x + x2) / 2)
        c1, c2, mid = b.node(x, top - w / 2), b.node(x2, top - w / 2), b.node(mid_x, top - w / 2)
        b.link(j, c1)
        b.link(c1, mid)
        b.link(mid, c2)
        b.link(c2, b.node(x2, yc))
        rh = _r(rng.uniform(3.5, 5.0))
        b.rects.append((_r(mid_x - 0.5), _r(top), _r(mid_x + 0.5), _r(top + 0.2)))
        b.rects.append((_r(mid_x - 2.5), _r(top + 0.2), _r(mid_x + 2.5), _r(top + 0.2 + rh)))
        centre = b.node(mid_x, _r(top + 0.2 + rh / 2))
        corner = b.node(_r(mid_x + 1.5 * float(rng.choice([1, -1]))), _r(top + 0.2 + rh / 2))
        b.link(mid, centre)
        b.link(centre, corner)
        b.locations[name] = corner
        b.branch[name] = name
    elif kind == "deep_room":  # a 12-18 m corridor ending at a door and a room
        up = int(rng.choice([1, -1]))
        h = _r(rng.uniform(12.0, 18.0))
        y0, y1 = (w, w + h) if up > 0 else (-h, 0.0)
        b.rects.append((_r(x - w / 2), y0, _r(x + w / 2), y1))
        end = y1 if up > 0 else y0
        rw, rh = 5.0, _r(rng.uniform(3.5, 5.0))
        b.rects.append((_r(x - 0.5), _r(end if up > 0 else end - 0.2), _r(x + 0.5),
                        _r(end + 0.2 if up > 0 else end)))
        ry0 = end + 0.2 if up > 0 else end - 0.2 - rh
        b.rects.append((_r(x - rw / 2), _r(ry0), _r(x + rw / 2), _r(ry0 + rh)))
        tip = b.node(x, _r(end - up * 1.0))
        centre = b.node(x, _r(ry0 + rh / 2))
        corner = b.node(_r(x + 1.5 * float(rng.choice([1, -1]))), _r(ry0 + rh / 2))
        b.link(j, tip)
        b.link(tip, centre)
        b.link(centre, corner)
        b.locations[name] = corner
        b.branch[name] = name
    else:  # open_plan: a wide opening into a floor of desks and pillars
        up = int(rng.choice([1, -1]))
        fw, fh = _r(rng.uniform(10.0, 14.0)), _r(rng.uniform(8.0, 10.0))
        x0 = _r(x - 1.0)
        y0 = w if up > 0 else -fh
        b.rects.append((x0, _r(y0), _r(x0 + fw), _r(y0 + fh)))
        cy = _r(y0 + fh / 2)
        far = _r(x0 + fw - 1.5)
        centre, corner = b.node(x, cy), b.node(far, _r(cy + up * (fh / 2 - 1.5)))
        knee = b.node(far, cy)
        b.link(j, centre)
        b.link(centre, knee)
        b.link(knee, corner)
        lines = shapely.LineString([(x, yc), (x, cy), (far, cy), b.nodes[corner]])
        keep_out = lines.buffer(AISLE + 0.3)
        for px in np.arange(x0 + 3.0, x0 + fw - 1.0, 3.0):
            for py in np.arange(y0 + 2.0, y0 + fh - 1.0, 3.0):
                if rng.uniform() < 0.5:
                    r = (px - DESK[0] / 2, py - DESK[1] / 2, px + DESK[0] / 2, py + DESK[1] / 2)
                else:
                    r = (px - PILLAR / 2, py - PILLAR / 2, px + PILLAR / 2, py + PILLAR / 2)
                if not shapely.box(*r).intersects(keep_out):
                    b.holes.append(tuple(_r(v) for v in r))  # type: ignore[arg-type]
        b.locations[name] = corner
        b.branch[name] = name


def tree_paths(b: Building, start: int, goals: list[int]) -> list[np.ndarray]:
    """Shortest centreline paths (as (P, 2) points) from ``start`` to each goal node."""
    pts = np.asarray(b.nodes, dtype=float)
    e = np.asarray(b.edges)
    length = np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1)
    g = coo_matrix((length, (e[:, 0], e[:, 1])), shape=(len(pts),) * 2).tocsr()
    _, pred = dijkstra(g, directed=False, indices=start, return_predecessors=True)
    out = []
    for t in goals:
        seq = [t]
        while seq[-1] != start:
            seq.append(int(pred[seq[-1]]))
        out.append(pts[seq[::-1]])
    return out


def _arc(path: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


def _at(path: np.ndarray, u: float) -> np.ndarray:
    a = _arc(path)
    return np.array([np.interp(u, a, path[:, 0]), np.interp(u, a, path[:, 1])])


def relay_positions(paths: list[np.ndarray], count: int) -> list[np.ndarray]:
    """The tree's corners, then the middle of the longest gap, up to ``count`` relays."""
    relays: list[np.ndarray] = []
    for p in paths:
        for q in p[2:-1]:  # corners and junctions (the first two points are in the start room)
            if all(np.linalg.norm(q - r) > 0.8 for r in relays):
                relays.append(q.astype(float))
    relays = relays[:count]
    while len(relays) < count:
        best = (-1.0, paths[0], 0.0)
        for p in paths:
            on = sorted({0.0, float(_arc(p)[-1])}
                        | {_project(p, r) for r in relays if _dist(p, r) < 0.05})
            gaps = np.diff(on)
            k = int(np.argmax(gaps))
            if gaps[k] > best[0]:
                best = (float(gaps[k]), p, 0.5 * (on[k] + on[k + 1]))
        relays.append(_at(best[1], best[2]))
    return relays


def _project(path: np.ndarray, q: np.ndarray) -> float:
    line = shapely.LineString(path)
    return float(line.project(shapely.Point(q)))


def _dist(path: np.ndarray, q: np.ndarray) -> float:
    return float(shapely.LineString(path).distance(shapely.Point(q)))


@dataclass
class Instance:
    """One suite instance: its files and witness."""

    name: str
    mission: dict[str, Any]
    map_yaml: dict[str, Any]
    grid: bool
    witness: list[list[list[float]]]  # formations (one for a goal task, per point for a patrol)
    kinds: list[str]
    image: np.ndarray | None = None

    def write(self, root: Path) -> Path:
        """Write the map (polygon YAML, or map_server YAML + PGM) and mission; the path."""
        root.mkdir(parents=True, exist_ok=True)
        if self.image is not None:
            h, w = self.image.shape
            (root / f"{self.name}.pgm").write_bytes(f"P5\n{w} {h}\n255\n".encode()
                                                    + self.image.tobytes())
        (root / f"{self.name}-map.yaml").write_text(yaml.safe_dump(self.map_yaml, sort_keys=False))
        path = root / f"{self.name}.yaml"
        path.write_text(yaml.safe_dump(self.mission, sort_keys=False))
        return path


def raster(free: shapely.Geometry, resolution: float = 0.05) -> tuple[np.ndarray, list[float]]:
    """A map_server image (row 0 at the top; 254 free, 0 occupied) and its origin."""
    x0, y0, x1, y1 = free.bounds
    x0, y0 = x0 - 0.5, y0 - 0.5
    nx, ny = int(np.ceil((x1 + 0.5 - x0) / resolution)), int(np.ceil((y1 + 0.5 - y0) / resolution))
    cx = x0 + (np.arange(nx) + 0.5) * resolution
    cy = y0 + (np.arange(ny) + 0.5) * resolution
    gx, gy = np.meshgrid(cx, cy)
    inside = shapely.contains_xy(free, gx.ravel(), gy.ravel()).reshape(ny, nx)
    img = np.where(inside, 254, 0).astype(np.uint8)[::-1]
    return np.ascontiguousarray(img), [round(x0, 6), round(y0, 6), 0.0]
