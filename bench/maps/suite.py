"""Suite instances: a building, its mission and a witness confirmed by an independent check.

    .venv/bin/python bench/maps/suite.py -o suite/ [--count 48] [--seed 0]

writes every instance (``NAME.yaml`` mission, ``NAME-map.yaml`` map, a PGM for map_server
maps, ``NAME-witness.yaml``). See :mod:`buildings` for how they are drawn.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))

from buildings import (  # noqa: E402
    A_TOTAL,
    CHANNEL,
    CONFIDENCE,
    KINDS,
    MARGIN,
    MAX_MOBILE,
    WITNESS_EXTRA,
    Building,
    Instance,
    building,
    raster,
    relay_positions,
    tree_paths,
)

from commsnav.core.mission.loader import load_mission  # noqa: E402
from commsnav.core.mission.team import routing_spec  # noqa: E402
from commsnav.core.routing.oracle import solve_cvxpy  # noqa: E402

PATROL_EVERY = 5  # every fifth instance is a patrol
RADIUS = 0.23


def confirm(mission_path: Path, witness: list[list[list[float]]]) -> float:
    """The lowest routing slack of the witness formations; -inf if one breaks the geometry.

    Independent of the planner: plain shapely distances for the discs and separations, the
    cvxpy statement of the routing (core.routing.oracle), the goals' tolerance.
    """
    mission = load_mission(mission_path)
    spec = mission.spec
    free, edge = mission.map.free, mission.map.free.boundary
    p = spec.planner
    rspec = routing_spec(mission)
    channel = mission.channel()
    lowest = np.inf
    for f in np.asarray(witness, dtype=float):
        for i, r in enumerate(spec.robots):
            if r.is_static:
                continue
            pt = shapely.Point(f[i])
            if not free.contains(pt) or edge.distance(pt) < r.radius + p.clearance:
                return -np.inf
            for j in range(i):
                sep = max(p.safe_distance, r.radius + spec.robots[j].radius)
                if np.linalg.norm(f[i] - f[j]) < sep:
                    return -np.inf
        for g in spec.task.goals or []:
            if np.linalg.norm(f[mission.index(g.robot)] - mission.point(g.at)) > g.tolerance:
                return -np.inf
        mean, var = channel.matrices(f)
        lowest = min(lowest, solve_cvxpy(rspec, mean, var, p.margin).slack)
    return float(lowest)


def _slots(yc: float) -> list[tuple[float, float]]:
    return [(x, round(yc + dy, 3)) for x in (2.0, 3.2, 4.4) for dy in (-1.2, 0.0, 1.2)]


def _pick(rng: np.random.Generator, b: Building, n: int) -> list[str]:
    """n locations, distinct branches first."""
    names = list(rng.permutation(sorted(b.locations)))
    out, seen = [], set()
    for name in names:
        if b.branch[name] not in seen:
            out.append(str(name))
            seen.add(b.branch[name])
    out += [str(x) for x in names if x not in out]
    return out[:n]


def _mission(name: str, b: Building, robots: list[dict[str, Any]], flows: list[dict[str, Any]],
             task: dict[str, Any]) -> dict[str, Any]:
    return {"name": name, "description": f"generated building ({', '.join(b.kinds)})",
            "map": f"{name}-map.yaml", "robots": robots, "flows": flows, "task": task,
            "channel": dict(CHANNEL), "planner": {"margin": MARGIN}}


def _route_points(b: Building, seq: list[str]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Patrol points 1 m apart along the centreline route, each with its tree path."""
    ap = b.nodes.index((0.8, round(b.nodes[b.locations["end"]][1], 3)))
    out = []
    for a, c in zip(seq, seq[1:] + seq[:1], strict=True):
        leg = tree_paths(b, b.locations[a], [b.locations[c]])[0]
        seg = np.linalg.norm(np.diff(leg, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        for u in np.arange(0.0, arc[-1], 1.0):
            k = min(int(np.searchsorted(arc, u, side="right")) - 1, len(leg) - 2)
            q = leg[k] + (u - arc[k]) / max(seg[k], 1e-9) * (leg[k + 1] - leg[k])
            ends = [b.nodes.index((round(x, 3), round(y, 3))) for x, y in (leg[k], leg[k + 1])]
            paths = tree_paths(b, ap, ends)
            best = min(paths, key=lambda p: float(np.linalg.norm(np.diff(p, axis=0), axis=1)
                                                  .sum() + np.linalg.norm(p[-1] - q)))
            out.append((q, np.vstack([best, q[None]])))
    return out


def instance(seed: int, k: int, root: Path, family: tuple[str, ...] = KINDS,
             prefix: str = "b") -> tuple[Instance, Path, int]:
    """Instance k of the suite with this seed, written under ``root``; and the redraws.

    ``family``: the feature kinds buildings are drawn from (buildings.KINDS or NEW_KINDS);
    every fifth instance of KINDS is a patrol, NEW_KINDS has goal tasks only.
    """
    for attempt in range(40):
        rng = np.random.default_rng([seed, k, attempt])
        b = building(rng, family)
        patrol = family == KINDS and k % PATROL_EVERY == PATROL_EVERY - 1  # goal tasks only
        got = _compose(rng, b, f"{prefix}{seed}-{k:02d}", patrol, bool(k % 2), root)
        if got is not None:
            return got[0], got[1], attempt
    raise RuntimeError(f"instance {k}: no feasible draw in 40 attempts")


def _compose(rng: np.random.Generator, b: Building, name: str, patrol: bool, grid: bool,
             root: Path) -> tuple[Instance, Path] | None:
    yc = b.nodes[b.locations["end"]][1]
    slots = [tuple(s) for s in rng.permutation(_slots(yc))]
    n_sense = 1 if patrol else int(rng.integers(1, min(3, len(b.locations)) + 1))
    picks = _pick(rng, b, int(rng.integers(2, 4)) if patrol else n_sense)
    if patrol and len(picks) < 2:
        return None
    sensing = [f"scout{i + 1}" for i in range(n_sense)]
    ap = np.array([0.8, yc])
    if patrol:
        points = _route_points(b, picks)
        targets = [(q, [path]) for q, path in points]
    else:
        goal_nodes = [b.locations[g] for g in picks]
        paths = tree_paths(b, b.nodes.index((0.8, round(yc, 3))), goal_nodes)
        targets = [(np.array([b.point(g) for g in picks]), paths)]
    flows = [{"source": s, "destination": "ap", "a_min": round(A_TOTAL / n_sense, 4),
              "confidence": CONFIDENCE} for s in sensing]
    task = ({"patrol": {"robot": sensing[0], "sequence": picks, "laps": 2, "tolerance": 0.5}}
            if patrol else {"goals": [{"robot": s, "at": g, "tolerance": 0.5}
                                      for s, g in zip(sensing, picks, strict=True)]})
    locs = {n: [float(v) for v in b.point(n)] for n in b.locations}
    free = b.free()
    extra = float(rng.uniform())  # where in [needed, MAX_MOBILE] the team size lies
    for n_relay in range(0, MAX_MOBILE - n_sense + 1):
        least = max(3, n_sense + n_relay)
        n_support = least + int(extra * (MAX_MOBILE - least + 1)) - n_sense
        robots = [{"id": "ap", "role": "access_point", "start": [float(ap[0]), float(ap[1])]}]
        ids = sensing + [f"relay{i + 1}" for i in range(n_support)]
        for rid, slot in zip(ids, slots, strict=False):
            robots.append({"id": rid, "role": "sensing" if rid in sensing else "support",
                           "start": [float(slot[0]), float(slot[1])], "radius": RADIUS})
        witness = []
        for goal_points, paths in targets:
            f = np.array([r["start"] for r in robots], dtype=float)
            for i in range(n_sense if not patrol else 1):
                f[1 + i] = goal_points[i] if not patrol else goal_points
            for i, q in enumerate(relay_positions(paths, n_relay)):
                f[1 + n_sense + i] = q
            witness.append(f.tolist())
        inst = Instance(name, _mission(name, b, robots, flows, task),
                        {"name": name, "free": [list(r) for r in b.rects],
                         "obstacles": [list(r) for r in b.holes], "locations": locs},
                        grid, witness, b.kinds)
        with tempfile.TemporaryDirectory() as tmp:
            if confirm(inst.write(Path(tmp)), witness) < MARGIN + WITNESS_EXTRA:
                continue
        if grid:
            img, origin = raster(free)
            inst.image = img
            inst.map_yaml = {"image": f"{name}.pgm", "resolution": 0.05, "origin": origin,
                             "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196,
                             "name": name, "locations": locs}
        path = inst.write(root)
        if confirm(path, witness) < MARGIN:  # the written (grid) map must agree
            continue
        (root / f"{name}-witness.yaml").write_text(yaml.safe_dump(
            {"kinds": b.kinds, "grid": grid, "patrol": patrol, "formations": witness}))
        return inst, path
    return None


def main() -> None:
    """Write the suite."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--count", type=int, default=48)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for k in range(args.count):
        inst, path, redraws = instance(args.seed, k, args.output)
        print(f"{inst.name}: {', '.join(inst.kinds)}; {'grid' if inst.grid else 'polygon'}; "
              f"{len(inst.mission['robots']) - 1} mobile; redraws {redraws} -> {path}")


if __name__ == "__main__":
    main()
