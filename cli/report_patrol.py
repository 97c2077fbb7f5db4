"""The report's patrol figures (paper Fig. 2): the rate at each place, and along a lap."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import TwoSlopeNorm

from commsnav.cli import draw
from commsnav.cli.draw import crop
from commsnav.cli.report_figures import (
    FigureFile,
    a_min_line,
    band,
    panel_grid,
    rate_axes,
    save,
    system_colour,
)
from commsnav.runlog.analysis import DISTANCE_BIN, RunSet, patrol_laps

HEX_SIZE = 0.5  # m, width of a hexagon of the rate map
PATROL_CMAP = "RdYlGn"  # red below a_min, green above


def patrol_rate_map(run: RunSet, path: Path) -> FigureFile:
    """Fig. 2a: the map coloured by the mean delivered rate at each place the leader visited."""
    assert run.mission is not None
    mission = run.mission
    systems = run.systems
    xmin, ymin, xmax, ymax = mission.map.bounds
    assert mission.spec.task.patrol is not None
    places = np.array([mission.point(n) for n in mission.spec.task.patrol.sequence])
    used = np.concatenate([places] + [t.positions.reshape(-1, 2) for t in run.trials])
    probe, ax0 = plt.subplots()
    width, height = crop(ax0, mission, used)
    plt.close(probe)
    fig, axes = panel_grid(len(systems), width, height)
    a_min = float(run.trials[0].a_min[0])
    norm = TwoSlopeNorm(vmin=0.0, vcenter=min(max(a_min, 1e-3), 0.999), vmax=1.0)
    image = None
    for ax, system in zip(axes, systems, strict=True):
        trials = run.of(system)
        draw.draw_map(ax, mission.map, locations=False)
        xy = np.concatenate([t.positions[t.t >= t.window, t.task_index] for t in trials])
        rate = np.concatenate([t.rates[t.t >= t.window, 0] for t in trials])
        grid = (max(1, int((xmax - xmin) / HEX_SIZE)), max(1, int((ymax - ymin) / (HEX_SIZE * np.sqrt(3)))))
        image = ax.hexbin(xy[:, 0], xy[:, 1], C=rate, reduce_C_function=np.mean, gridsize=grid,
                          extent=(xmin, xmax, ymin, ymax), cmap=PATROL_CMAP, norm=norm, zorder=3,
                          mincnt=1, linewidths=0.2)
        stations = np.stack([t.positions[:, :, :].mean(axis=0) for t in trials]).mean(axis=0)
        robots = mission.spec.robots
        support = [i for i, r in enumerate(robots) if i != trials[0].task_index]
        for i in support:
            ax.plot(*stations[i], marker="o", ms=8, mfc=draw.ROLE_COLOURS[robots[i].role], mec="black",
                    zorder=6, ls="")
            ax.annotate(robots[i].id, stations[i], xytext=(0, -13), textcoords="offset points",
                        ha="center", fontsize=7, zorder=6)
        for name in dict.fromkeys(mission.spec.task.patrol.sequence):
            x, y = mission.point(name)
            ax.plot(x, y, marker="s", ms=7, mfc="none", mec="black", mew=1.4, zorder=6)
            ax.annotate(name, (x, y), xytext=(6, 5), textcoords="offset points", fontsize=10,
                        fontweight="bold", zorder=7)
        crop(ax, mission, used)
        ax.set_title(f"{run.label}, {system}: mean delivered rate where the "
                     f"{trials[0].meta['task_robot']} was ({len(trials)} trial(s))", fontsize=10)
    if image is not None:
        bar = fig.colorbar(image, ax=axes, shrink=0.8, pad=0.02)
        bar.set_label(f"mean delivered rate (yellow: a_min = {a_min:g})")
    draw.write_png(fig, path, dpi=130, bbox_inches="tight")
    return FigureFile(
        path, f"{run.label}: delivered rate at each place",
        f"The map coloured by the mean delivered rate while the patrolling robot was in each "
        f"{HEX_SIZE:g} m hexagon (after the warm-up; red below a_min, green above), the sensing "
        "locations (squares) and the other robots' mean positions (discs) (paper Fig. 2a).",
    )


def patrol_rate_vs_distance(run: RunSet, path: Path) -> FigureFile:
    """Fig. 2b: rate against distance since the lap's start, mean and band over laps."""
    assert run.mission is not None
    fig, ax = plt.subplots(figsize=(10.0, 4.8))
    marks: list[tuple[float, str]] = []
    laps_text = []
    for system in run.systems:
        laps = patrol_laps(run.of(system), run.mission)
        band(ax, laps.profile, system_colour(system), f"{system} (mean ± 1σ over {laps.laps} laps)")
        marks = marks or laps.marks
        laps_text.append(f"{system}: {laps.laps} laps, {laps.complete} back at {laps.names[0]}")
    a_min_line(ax, float(run.trials[0].a_min[0]), colour="#d62728", style=":")
    for d, name in marks:
        ax.axvline(d, color="black", ls="--", lw=0.8, alpha=0.7)
        ax.annotate(name, (d, 1.0), xytext=(3, 0), textcoords="offset points", fontsize=9, fontweight="bold")
    rate_axes(ax, f"distance travelled since the visit of {run.mission.spec.task.patrol.sequence[0]} "
                  f"in each lap (m)" if run.mission.spec.task.patrol else "distance (m)", run.trials[0])
    ax.set_title(f"{run.label}: delivered rate along a patrol lap ({'; '.join(laps_text)})", fontsize=10)
    ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
    save(fig, path)
    return FigureFile(
        path, f"{run.label}: rate along a lap",
        f"Delivered rate against the distance travelled since the lap's first sensing location, "
        f"laps overlaid ({DISTANCE_BIN:g} m bins): mean (solid) and one-sigma band (dotted) over "
        "laps; dashed verticals mark the sensing locations (mean distance of the visit), the red "
        "dotted line a_min. The approach from the start to the first location is not part of a "
        "lap (paper Fig. 2b).",
    )
