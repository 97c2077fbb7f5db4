"""``commsnav report`` on small simulated runs: figures, report.md, and statistics that match
what an independent reading of the CSV gives (pure python, none of commsnav's code)."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
from pathlib import Path

import pytest
import yaml
from PIL import Image

from helpers import ROOT

DURATION = "25"


def _cli(*args: object) -> int:
    from commsnav.cli.app import app
    from commsnav.cli.common import run_guarded

    return run_guarded(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """A corner run (all systems) and a run with an early, short stall (same plan), 2 trials each."""
    root = tmp_path_factory.mktemp("runs")
    corner = root / "corner"
    assert _cli("simulate", "levine-corner", "--system", "all", "--trials", "2", "--duration", DURATION,
                "-o", corner, "--json") == 0
    data = yaml.safe_load((ROOT / "missions" / "levine-stall.yaml").read_text())
    data["map"] = str(ROOT / "maps" / "levine-grw.yaml")
    data["simulation"]["events"] = [
        {"type": "motor_stall", "robot": "support2", "trigger": {"at_time": 6.0}, "duration": 8.0}
    ]
    mission = root / "early-stall.yaml"
    mission.write_text(yaml.safe_dump(data))
    stall = root / "stall"
    stall.mkdir()
    for system in ("hybrid", "centralized"):
        # another mission file with the same robots, starts, flows and channel: --ignore-digest;
        # a directory never holds two runs, so each system is simulated apart and moved in
        assert _cli("simulate", mission, "--plan", corner / "plan.json", "--ignore-digest", "--system",
                    system, "--trials", "2", "--duration", DURATION, "-o", root / system, "--json") == 0
        shutil.move(root / system / system, stall / system)
    return {"corner": corner, "stall": stall}


def colour_count(path: Path) -> int:
    with Image.open(path) as im:
        return len(im.convert("RGB").getcolors(maxcolors=1 << 20) or [])


def test_report_writes_figures_and_a_self_contained_markdown(run_cli, runs, tmp_path):
    out = tmp_path / "report"
    res = run_cli("report", runs["corner"], runs["stall"], "-o", out, "--json")
    assert res.code == 0, res.err
    info = json.loads(res.out)
    names = {Path(f).name for f in info["figures"]}
    assert names == {"levine-corner-rate-distance.png", "levine-corner-map.png",
                     "levine-stall-rate-distance.png", "levine-stall-map.png", "levine-stall-rate-time.png"}
    for name in names:
        with Image.open(out / name) as im:
            assert im.format == "PNG" and im.size[0] > 600 and im.size[1] > 300
        assert colour_count(out / name) > 20, name
    md = (out / "report.md").read_text()
    for name in names:
        assert f"]({name})" in md  # relative links, next to report.md
    assert "## Summary per system" in md and "levine-stall/centralized" in md
    expected = [f"levine-corner/{s}" for s in ("hybrid", "centralized", "distributed")]
    expected += [f"levine-stall/{s}" for s in ("hybrid", "centralized")]
    assert set(info["summary"]) == set(expected)
    assert info["runs"][1]["events"] is True and info["runs"][0]["events"] is False
    assert json.loads((out / "summary.json").read_text())["summary"] == info["summary"]


def test_text_output_prints_the_table(run_cli, runs, tmp_path):
    res = run_cli("report", runs["corner"], "-o", tmp_path / "r")
    assert res.code == 0, res.err
    assert "summary per system" in res.out and "centralized" in res.out and "report written to" in res.out


def _independent(trial: Path) -> dict[str, float]:
    """Statistics of one trial from its CSV with plain python (left Riemann sums, as documented)."""
    meta = json.loads((trial / "run.json").read_text())
    flow = meta["flows"][0]
    a_min, window, task = flow["a_min"], meta["window"], meta["task_robot"]
    with (trial / "log.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    times, rates, xy = [], [], []
    for row in rows:
        if row["robot"] == task:
            times.append(float(row["t"]))
            rates.append(float(row[f"rate_{flow['label']}"]))
            xy.append((float(row["x"]), float(row["y"])))
    keep = [i for i, t in enumerate(times) if t >= window]
    t = [times[i] for i in keep]
    r = [rates[i] for i in keep]
    total = below = area = ambiguous = 0.0
    for i in range(len(t) - 1):
        dt = t[i + 1] - t[i]
        total += dt
        area += r[i] * dt
        below += dt if r[i] < a_min else 0.0
        ambiguous += dt if abs(r[i] - a_min) < 1e-4 else 0.0
    dist = sum(math.dist(xy[i], xy[i + 1]) for i in range(len(xy) - 1))
    return {"mean_rate": area / total, "min_rate": min(r), "time_below": below,
            "fraction_above": 1 - below / total, "distance": dist, "ambiguous": ambiguous,
            "duration": times[-1]}


def _mean_sd(values: list[float]) -> tuple[float, float]:
    mean = sum(values) / len(values)
    return mean, math.sqrt(sum((v - mean) ** 2 for v in values) / len(values))


def test_statistics_equal_an_independent_reading_of_the_csv(run_cli, runs, tmp_path):
    res = run_cli("report", runs["corner"], "-o", tmp_path / "r", "--json")
    assert res.code == 0, res.err
    table = json.loads(res.out)["runs"][0]["systems"]
    stored = json.loads((runs["corner"] / "summary.json").read_text())
    for system in ("hybrid", "centralized", "distributed"):
        trials = sorted((runs["corner"] / system).glob("trial-*"))
        mine = [_independent(t) for t in trials]
        metas = [json.loads((t / "run.json").read_text()) for t in trials]
        row = table[system]
        for key in ("mean_rate", "min_rate", "time_below", "fraction_above"):
            assert row[key] == pytest.approx(_mean_sd([m[key] for m in mine]), abs=1e-9), (system, key)
        assert row["worst_rate"] == pytest.approx(min(m["min_rate"] for m in mine), abs=1e-12)
        assert row["goal_reached"] == sum(m["outcome"]["task_done"] for m in metas)
        assert row["collisions"] == sum(m["outcome"]["collisions"] for m in metas)
        assert row["trials"] == len(trials) == 2
        # ... and they agree with what the simulator wrote in run.json and summary.json
        for m, meta in zip(mine, metas, strict=True):
            out = meta["outcome"]
            assert out["flows"][0]["mean_rate"] == pytest.approx(m["mean_rate"], abs=1e-4)
            assert out["flows"][0]["min_rate"] == pytest.approx(m["min_rate"], abs=1e-4)
            # samples logged as exactly a_min may have been a hair below it in the simulator
            assert abs(out["flows"][0]["time_below"] - m["time_below"]) <= m["ambiguous"] + 1e-6
            assert out["sensing_distance"] == pytest.approx(m["distance"], abs=1e-3)
            assert out["duration"] == pytest.approx(m["duration"])
        assert row["mean_rate"][0] == pytest.approx(stored[system]["mean_rate"][0], abs=1e-4)
        assert row["goal_reached"] == stored[system]["goal_reached"]


def test_a_single_trial_directory_and_the_event_pairing(runs, tmp_path):
    from commsnav.runlog.analysis import event_intervals, event_pairs, load_runs

    sets = load_runs([runs["stall"], runs["corner"] / "hybrid" / "trial-00"])
    assert [len(s.trials) for s in sets] == [4, 1]
    pairs = event_pairs(sets)
    assert [(p.system, len(p.with_event), len(p.without)) for p in pairs] == [("hybrid", 2, 1)]
    (start, end), = event_intervals(pairs[0].with_event[0])
    assert start == pytest.approx(6.0, abs=0.11) and end == pytest.approx(14.0, abs=0.11)


def test_animation_gif(run_cli, runs, tmp_path, monkeypatch):
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "ffmpeg").write_text('#!/bin/sh\nfor last; do :; done\ncat > "$last"\n')  # stdin to the last arg
    (fake / "ffmpeg").chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake}{os.pathsep}{os.environ['PATH']}")
    out = tmp_path / "anim"
    res = run_cli("report", runs["stall"], "-o", out, "--animate", "--json")
    assert res.code == 0, res.err
    gifs = sorted(out.glob("*.gif"))
    assert [g.name for g in gifs] == ["levine-stall-centralized-trial-00.gif",
                                      "levine-stall-hybrid-trial-00.gif"]
    for gif in gifs:
        with Image.open(gif) as im:
            assert im.n_frames == 51  # 25 s at 2 frames per second, both ends
            assert im.size[0] >= 400
        mp4 = gif.with_suffix(".mp4")
        assert mp4.stat().st_size == im.size[0] * im.size[1] * 3 * 51  # raw frames reached "ffmpeg"
    assert f"]({gifs[0].name})" in (out / "report.md").read_text()
