"""Patrol figures of ``commsnav report`` on a synthetic run written in the documented format.

The run is made up (no simulation): the leader of the bundled levine-patrol mission drives
the sequence A, B, C, D, E, B, C in straight lines along the corridors at 0.5 m/s for a few
laps, the support robots wait at B, C and D, and the delivered rate is 0.8 except in the 5 m
after each visit of A, where it is 0.2 (the paper's drop at A).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
from PIL import Image

from commsnav.core.mission.loader import load_mission

DT = 0.1
SPEED = 0.5
LAPS = 3
DROP_AFTER_A = 5.0  # m


def _leg(a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
    """Points every SPEED * DT metres from a to b (b excluded)."""
    length = float(np.linalg.norm(b - a))
    steps = max(1, int(math.ceil(length / (SPEED * DT))))
    return [a + (b - a) * s / steps for s in range(steps)]


def patrol_track(mission) -> tuple[np.ndarray, np.ndarray]:
    """The leader's positions and the distance since the last visit of A, per 0.1 s."""
    p = {n: np.asarray(mission.point(n)) for n in "ABCDE"}
    start = np.asarray(mission.spec.robots[-1].start, dtype=float)
    # corridor corners: via D to go up to E, and back through D
    lap = ["A", "B", "C", "D", "E", "D", "B", "C"]
    route = [start, np.array([start[0], 1.0])]
    for _ in range(LAPS):
        route += [p[n] for n in lap]
    route.append(p["A"])
    pts: list[np.ndarray] = []
    for a, b in zip(route[:-1], route[1:], strict=True):
        pts += _leg(a, b)
    pts += [p["A"]] * 20  # wait at the end
    xy = np.asarray(pts)
    since_a = np.full(len(xy), np.inf)
    d = 0.0
    for i in range(1, len(xy)):
        d += float(np.linalg.norm(xy[i] - xy[i - 1]))
        if np.linalg.norm(xy[i] - p["A"]) < 0.05:
            d = 0.0
        since_a[i] = d
    since_a[: np.argmax(np.linalg.norm(xy - p["A"], axis=1) < 0.05)] = np.inf
    return xy, since_a


def write_patrol_run(root: Path, trials: int = 2) -> Path:
    """A run directory DIR/hybrid/trial-NN of the levine-patrol mission, made up."""
    mission = load_mission("levine-patrol")
    ids = mission.ids
    roles = [r.role for r in mission.spec.robots]
    stations = {"support1": "B", "support2": "C", "support3": "D"}
    xy, since_a = patrol_track(mission)
    rng = np.random.default_rng(1)
    for trial in range(trials):
        d = root / "hybrid" / f"trial-{trial:02d}"
        d.mkdir(parents=True)
        rate = np.where(since_a < DROP_AFTER_A, 0.2, 0.8) + rng.normal(0, 0.03, len(xy))
        rate[:20] = np.linspace(0, 0.8, 20)
        with (d / "log.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t", "robot", "role", "x", "y", "waypoint", "speed", "stalled", "failed",
                        "rate_leader_ap", "margin_leader_ap"])
            for n in range(len(xy)):
                t = round(n * DT, 4)
                for rid, role in zip(ids, roles, strict=True):
                    if rid == "leader":
                        x, y = xy[n]
                    elif rid in stations:
                        x, y = mission.point(stations[rid])
                        y += 0.4
                    else:
                        x, y = mission.spec.robots[0].start
                    w.writerow([t, rid, role, round(float(x), 5), round(float(y), 5), 0,
                                SPEED if rid == "leader" else 0.0, 0, 0, round(float(rate[n]), 5), 0.1])
        with (d / "routes.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t", "flow", "source", "target", "alpha"])
            for n in range(len(xy)):
                w.writerow([round(n * DT, 4), "leader_ap", "leader", "support3", 0.9])
        meta = {
            "mission": "levine-patrol", "mission_file": mission.source, "mission_digest": mission.digest,
            "system": "hybrid", "trial": trial, "seed": 0,
            "flows": [{"label": "leader_ap", "source": "leader", "destination": "ap", "a_min": 0.3}],
            "robots": [{"id": i, "role": r} for i, r in zip(ids, roles, strict=True)],
            "task_robot": "leader", "window": 2.0, "status": "finished", "events": [],
            "outcome": {"task_done": True, "time_to_goal": round((len(xy) - 1) * DT, 4),
                        "duration": round((len(xy) - 1) * DT, 4), "collisions": 0,
                        "sensing_distance": 0.0, "flows": []},
        }
        (d / "run.json").write_text(json.dumps(meta))
    return root


def colours(path: Path) -> int:
    with Image.open(path) as im:
        return len(im.convert("RGB").getcolors(maxcolors=1 << 20) or [])


def test_patrol_figures_from_a_synthetic_run(run_cli, tmp_path):
    runs = write_patrol_run(tmp_path / "patrol")
    out = tmp_path / "report"
    res = run_cli("report", runs, "-o", out, "--json")
    assert res.code == 0, res.err
    info = json.loads(res.out)
    assert info["runs"][0]["patrol"] is True
    names = {Path(f).name for f in info["figures"]}
    assert names == {"levine-patrol-patrol-map.png", "levine-patrol-patrol-laps.png"}
    for name in names:
        with Image.open(out / name) as im:
            assert im.size[0] > 600 and im.size[1] > 300
        assert colours(out / name) > 20
    md = (out / "report.md").read_text()
    assert "(levine-patrol-patrol-map.png)" in md and "(levine-patrol-patrol-laps.png)" in md


def test_patrol_laps_find_the_drop_after_a(tmp_path):
    from commsnav.runlog.analysis import load_runs, patrol_laps

    run = load_runs([write_patrol_run(tmp_path / "patrol", trials=1)])[0]
    assert run.mission is not None
    laps = patrol_laps(run.trials, run.mission)
    assert laps.laps == LAPS and laps.complete == LAPS  # the final visit of A starts no lap
    assert [name for _, name in laps.marks] == ["A", "B", "C", "D", "E", "B", "C"]
    dist = dict((name, d) for d, name in laps.marks[:5])
    assert abs(dist["B"] - 20.75) < 0.2 and abs(dist["E"] - 42.75) < 0.2  # along the corridors
    prof = laps.profile
    low = prof.x[prof.mean < 0.3]
    assert len(low) and low.max() < DROP_AFTER_A + 0.5  # below a_min only just after A
    assert np.nanmin(prof.mean[prof.x > DROP_AFTER_A + 1]) > 0.7
