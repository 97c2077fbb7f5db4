"""Missions on the real SLAM maps of bench/maps/real (see bench/maps/README.md).

    .venv/bin/python bench/maps/real_missions.py [-o bench/maps/real]

Each map has an access point and named places in different parts of the building, picked on
the map image before any plan was made and then moved by a fixed rule: to the nearest cell
centre of the cleaned map's largest free component with at least ``SNAP_CLEARANCE`` to the
walls. The mobile robots start at the cells of that kind nearest to the access point, at least
1.2 m from each other and from it (greedy, nearest first). Each mission sends one or two sensing
robots to such places; the team has MAX_MOBILE mobile robots, as the largest teams of the
generated suite. The channel, flows and margin are the generated suite's (bench/maps/buildings.py).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))

from buildings import A_TOTAL, CHANNEL, CONFIDENCE, MARGIN, MAX_MOBILE  # noqa: E402

HERE = Path(__file__).resolve().parent / "real"
RADIUS = 0.23
SNAP_CLEARANCE = 0.7  # m
SLOT_GAP = 1.2  # m between start positions

# map -> (access point, unused, places); places in different parts of the building
MAPS: dict[str, tuple[tuple[float, float], None, dict[str, tuple[float, float]]]] = {
    "willow": ((21.0, 44.0), None, {
        "north": (33.0, 52.5), "west": (9.0, 30.0), "lab": (40.0, 40.0), "south": (28.0, 8.0),
        "hall": (24.0, 22.0)}),
    "depot": ((2.0, 2.0), None, {
        "east": (28.0, 13.0), "southeast": (27.0, 1.5), "north": (10.0, 13.5),
        "middle": (20.0, 7.5)}),
    "warehouse": ((-12.0, -22.0), None, {
        "north": (0.0, 20.0), "aisle": (-4.0, -15.0), "east": (12.0, 0.0),
        "northwest": (-11.0, 10.0)}),
}
# mission name -> (map, goals)
MISSIONS: dict[str, tuple[str, list[str]]] = {
    "willow-north": ("willow", ["north"]), "willow-west": ("willow", ["west"]),
    "willow-lab-south": ("willow", ["lab", "south"]), "willow-west-hall": ("willow", ["west", "hall"]),
    "depot-east": ("depot", ["east"]), "depot-north-southeast": ("depot", ["north", "southeast"]),
    "warehouse-north": ("warehouse", ["north"]),
    "warehouse-east-aisle": ("warehouse", ["east", "aisle"]),
}


def good_cells(map_name: str) -> np.ndarray:
    """World centres (K, 2) of the cleaned largest component's cells with SNAP_CLEARANCE."""
    from scipy import ndimage

    from commsnav.core.mission.loader import load_map

    grid = load_map(HERE / f"{map_name}.yaml")[0].grid
    assert grid is not None
    labels, _ = ndimage.label(grid.cleaned)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    main = labels == int(np.argmax(sizes))
    clear = ndimage.distance_transform_edt(main) * grid.resolution
    rows, cols = np.nonzero(clear >= SNAP_CLEARANCE + grid.resolution)
    h = grid.cleaned.shape[0]
    x = grid.origin[0] + (cols + 0.5) * grid.resolution
    y = grid.origin[1] + (h - 1 - rows + 0.5) * grid.resolution
    return np.stack([x, y], axis=1)


def _snap(cells: np.ndarray, p: tuple[float, float]) -> list[float]:
    q = cells[int(np.argmin(np.linalg.norm(cells - np.asarray(p), axis=1)))]
    return [round(float(q[0]), 3), round(float(q[1]), 3)]


def _slots(cells: np.ndarray, ap: list[float], n: int) -> list[list[float]]:
    order = np.argsort(np.linalg.norm(cells - np.asarray(ap), axis=1), kind="stable")
    taken = [np.asarray(ap)]
    for k in order:
        if all(np.linalg.norm(cells[k] - t) >= SLOT_GAP for t in taken):
            taken.append(cells[k])
            if len(taken) == n + 1:
                break
    return [[round(float(v), 3) for v in t] for t in taken[1:]]


def mission(name: str, cells: np.ndarray) -> dict[str, Any]:
    """The mission document ``name`` of :data:`MISSIONS` (``cells``: :func:`good_cells`)."""
    map_name, goals = MISSIONS[name]
    ap = _snap(cells, MAPS[map_name][0])
    sensing = [f"scout{i + 1}" for i in range(len(goals))]
    ids = sensing + [f"relay{i + 1}" for i in range(MAX_MOBILE - len(goals))]
    robots: list[dict[str, Any]] = [{"id": "ap", "role": "access_point", "start": ap}]
    for rid, slot in zip(ids, _slots(cells, ap, len(ids)), strict=True):
        robots.append({"id": rid, "role": "sensing" if rid in sensing else "support",
                       "start": slot, "radius": RADIUS})
    flows = [{"source": s, "destination": "ap", "a_min": round(A_TOTAL / len(goals), 4),
              "confidence": CONFIDENCE} for s in sensing]
    return {"name": name, "description": f"real SLAM map {map_name}: {', '.join(goals)}",
            "map": f"{map_name}.yaml", "robots": robots, "flows": flows,
            "task": {"goals": [{"robot": s, "at": g, "tolerance": 0.5}
                               for s, g in zip(sensing, goals, strict=True)]},
            "channel": dict(CHANNEL), "planner": {"margin": MARGIN}}


def write(root: Path) -> list[Path]:
    """Write every mission (and the maps' locations) under ``root``; their paths."""
    out = []
    cells = {}
    for map_name, (_, _, places) in MAPS.items():
        path = root / f"{map_name}.yaml"
        doc = yaml.safe_load(path.read_text())
        doc.pop("locations", None)
        head = [ln for ln in path.read_text().splitlines() if ln.startswith("#")]
        path.write_text("\n".join(head) + "\n" + yaml.safe_dump(doc, sort_keys=False))
        cells[map_name] = good_cells(map_name)
        doc["locations"] = {k: _snap(cells[map_name], v) for k, v in places.items()}
        path.write_text("\n".join(head) + "\n" + yaml.safe_dump(doc, sort_keys=False))
    for name in MISSIONS:
        p = root / f"{name}.yaml"
        p.write_text(yaml.safe_dump(mission(name, cells[MISSIONS[name][0]]), sort_keys=False))
        out.append(p)
    return out


def main() -> None:
    """Write the missions and check that every start is in the cleaned free space."""
    from commsnav.core.mission.loader import load_mission

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, default=HERE)
    args = parser.parse_args()
    for p in write(args.output):
        m = load_mission(p)
        clear = m.map.clearance(m.starts)
        print(f"{p.name}: loaded; lowest start clearance {float(np.min(clear)):.2f} m")


if __name__ == "__main__":
    main()
