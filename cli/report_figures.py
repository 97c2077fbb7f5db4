"""The report's figures of goal missions: rate against distance, event pairs, maps (Fig. 1)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure as MplFigure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from commsnav.cli import draw
from commsnav.core import metrics
from commsnav.core.mission import Mission
from commsnav.runlog.analysis import (
    DISTANCE_BIN,
    EventPair,
    Profile,
    RunSet,
    event_intervals,
    rate_by_distance,
    rate_by_time,
)
from commsnav.runlog.reader import TrialLog

SYSTEM_COLOURS = {"hybrid": "#1f77b4", "centralized": "#ff7f0e", "distributed": "#7f7f7f"}
WITH_EVENT, WITHOUT_EVENT = "#d62728", "#1f77b4"  # the paper's Fig. 1d/e: red with, blue without
# paths of robots: none of the role colours (red, blue, green) nor the routes' purple
ROBOT_COLOURS = ("#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f", "#000000")
DPI = 130


@dataclass(frozen=True)
class FigureFile:
    """A figure written by the report.

    Attributes:
        path: the PNG (or GIF) file.
        title: a short title for report.md.
        caption: what it shows, for report.md.
    """

    path: Path
    title: str
    caption: str


def system_colour(system: str) -> str:
    """The colour of a system in every figure."""
    return SYSTEM_COLOURS.get(system, "#9467bd")


def save(fig: MplFigure, path: Path) -> None:
    """Save a figure as PNG (whole, to exactly ``path``) and close it."""
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    draw.write_png(fig, path, dpi=DPI)


def band(ax: Axes, prof: Profile, colour: str, label: str, dotted: bool = True) -> None:
    """A mean line and its one-sigma band (dotted edges and a light fill, as in Fig. 1c)."""
    ax.plot(prof.x, prof.mean, "-", color=colour, lw=1.8, label=label)
    lo, hi = prof.mean - prof.sd, prof.mean + prof.sd
    ax.fill_between(prof.x, lo, hi, color=colour, alpha=0.15, lw=0)
    if dotted:
        ax.plot(prof.x, lo, ":", color=colour, lw=1.1)
        ax.plot(prof.x, hi, ":", color=colour, lw=1.1)


def a_min_line(ax: Axes, a_min: float, colour: str = "black", style: str = "--") -> None:
    """The required rate as a horizontal line."""
    ax.axhline(a_min, color=colour, ls=style, lw=1.3, label=f"a_min = {a_min:g}")


def rate_axes(ax: Axes, xlabel: str, trial: TrialLog | None = None) -> None:
    """Axis labels and limits of a delivered-rate plot, in the unit of the trial's first flow."""
    unit = trial.rate_units[0] if trial is not None and trial.rate_units else metrics.RATE_UNIT_SLOT
    ax.set_xlabel(xlabel)
    ax.set_ylabel(f"delivered rate ({unit})")
    ax.set_ylim(-0.02, 1.05)
    ax.grid(alpha=0.3)


def goal_distance(trials: list[TrialLog]) -> float | None:
    """The longest distance the task robot travelled in a trial that reached its goal."""
    done = [t for t in trials if (t.meta.get("outcome") or {}).get("task_done")]
    return max((metrics.path_length(t.positions[:, t.task_index]) for t in done), default=None)


def rate_vs_distance(run: RunSet, path: Path) -> FigureFile:
    """Fig. 1c: rate against the sensing robot's distance, mean and band per system.

    The axis ends a little past the longest drive that reached the goal; a system whose task
    robot went on (e.g. dithering in a local minimum) says how far in its legend entry.
    """
    fig, ax = plt.subplots(figsize=(8.5, 4.8))
    profiles = {system: rate_by_distance(run.of(system)) for system in run.systems}
    reached = [d for d in (goal_distance(run.of(s)) for s in run.systems) if d is not None]
    limit = 1.05 * max(reached) + 1.0 if reached else None
    for system, prof in profiles.items():
        label = f"{system} (mean ± 1σ, {len(run.of(system))} trials)"
        drawn = prof.x[np.isfinite(prof.mean)]
        if limit is not None and len(drawn) and drawn.max() > limit:
            label += f", continues to {drawn.max():.0f} m"
        band(ax, prof, system_colour(system), label)
    first = run.trials[0]
    a_min_line(ax, float(first.a_min[0]))
    rate_axes(ax, f"distance travelled by {first.meta['task_robot']} (m)", first)
    if limit is not None:
        ax.set_xlim(0.0, limit)
    ax.set_title(f"{run.label}: delivered rate of {first.labels[0].replace('_', ' → ')} "
                 f"against distance travelled")
    ax.legend(loc="lower left", fontsize=8, framealpha=0.9)
    save(fig, path)
    return FigureFile(
        path, f"{run.label}: rate against distance",
        f"Delivered rate against the distance travelled by the sensing robot "
        f"({first.meta['task_robot']}), in {DISTANCE_BIN:g} m bins after the {first.window:g} s "
        "warm-up of the rate window: mean over trials (solid) and one-sigma band (dotted); bins "
        "reached by fewer than half the trials are not drawn; the axis ends just past the longest "
        "drive that reached the goal. Dashed: a_min (paper Fig. 1c).",
    )


def event_pairs_figure(pairs: list[EventPair], path: Path) -> FigureFile:
    """Fig. 1d/1e: rate against time with and without the event, the event's time shaded."""
    order = {"centralized": 0, "hybrid": 1}
    pairs = sorted(pairs, key=lambda p: (order.get(p.system, 2), p.system))
    fig, axes = plt.subplots(len(pairs), 1, figsize=(9.0, 3.4 * len(pairs)), squeeze=False)
    for ax, pair in zip(axes[:, 0], pairs, strict=True):
        _event_panel(ax, pair)
    axes[-1, 0].set_xlabel("time (s)")
    save(fig, path)
    names = ", ".join(p.system for p in pairs)
    return FigureFile(
        path, f"{pairs[0].event_label} vs {pairs[0].base_label}: rate against time",
        f"Delivered rate against time for {names}: red with the event ({pairs[0].event_label}), "
        f"blue without ({pairs[0].base_label}; drawn inside the red where they agree), mean over "
        "trials while at least half of them run (bold) and each trial (thin), trials paired by "
        "number (same seed); the shaded band is when a robot was stalled or "
        "failed in each trial (read from the log's stalled/failed columns), darker where trials "
        "overlap. Dashed: a_min (paper Fig. 1d/1e).",
    )


def _event_panel(ax: Axes, pair: EventPair) -> None:
    # red first and wider, blue on top: where the two agree the blue line runs inside the red
    for trials, colour, label, width in ((pair.with_event, WITH_EVENT, pair.event_label, 2.6),
                                         (pair.without, WITHOUT_EVENT, pair.base_label, 1.3)):
        prof = rate_by_time(trials)
        for row in prof.rows:
            ax.plot(prof.x, row, "-", color=colour, lw=0.4, alpha=0.2)
        ax.plot(prof.x, prof.mean, "-", color=colour, lw=width,
                label=f"{label} (mean of {len(trials)}, while at least half run)")
    shade = 0.35 / max(1, len(pair.with_event))
    for trial in pair.with_event:
        for start, end in event_intervals(trial):
            ax.axvspan(start, end, color=WITH_EVENT, alpha=shade, lw=0)
    a_min_line(ax, float(pair.with_event[0].a_min[0]))
    rate_axes(ax, "", pair.with_event[0])
    handles, labels = ax.get_legend_handles_labels()
    handles.append(Patch(color=WITH_EVENT, alpha=0.3, label="event active"))
    ax.legend(handles=handles, loc="lower left", fontsize=8, framealpha=0.9)
    ax.set_title(f"{pair.system}: {pair.event_label} (red) vs {pair.base_label} (blue)", fontsize=10)


def panel_grid(count: int, width: float, height: float) -> tuple[MplFigure, list[Axes]]:
    """Map panels: side by side for tall maps, two per row for wide ones."""
    cols = min(count, 3 if height > width else 2)
    rows = math.ceil(count / cols)
    panel_w = 6.5 if cols > 1 else 9.0
    panel_h = max(3.0, min(panel_w * height / max(width, 1e-6), 9.0)) + 0.9
    fig, axes = plt.subplots(rows, cols, figsize=(panel_w * cols, panel_h * rows), squeeze=False,
                             layout="constrained")
    flat = list(axes.ravel())
    for ax in flat[count:]:
        ax.set_visible(False)
    return fig, flat[:count]


def draw_goals(ax: Axes, mission: Mission) -> None:
    """Goal tolerance circles."""
    for goal in mission.spec.task.goals or []:
        gx, gy = mission.point(goal.at)
        ax.add_patch(Circle((gx, gy), goal.tolerance, fc="none", ec="#2ca02c", lw=1.2, ls="--", zorder=3))


def trajectories(
    ax: Axes, mission: Mission, trial: TrialLog, others: list[TrialLog]
) -> list[tuple[str, str]]:
    """Every mobile robot's path in one trial; the task robot's paths in the other trials."""
    legend = []
    moving = [i for i, r in enumerate(mission.spec.robots) if not r.is_static]
    for n, i in enumerate(moving):
        colour = ROBOT_COLOURS[n % len(ROBOT_COLOURS)]
        xy = trial.positions[:, i]
        ax.plot(xy[:, 0], xy[:, 1], "-", color=colour, lw=1.4, alpha=0.9, zorder=4.5)  # above routes
        legend.append((f"{trial.ids[i]} path", colour))
        if i == trial.task_index and others:
            for other in others:
                xy = other.positions[:, other.task_index]
                ax.plot(xy[:, 0], xy[:, 1], "-", color=colour, lw=0.6, alpha=0.3, zorder=2)
            legend.append((f"{trial.ids[i]} in the other trials (faint)", colour))
    return legend


def mark_events(ax: Axes, trial: TrialLog) -> None:
    """A red cross where each robot was when its stall or failure began."""
    flags = trial.stalled | trial.failed
    for i in range(flags.shape[1]):
        starts = np.flatnonzero(np.diff(flags[:, i].astype(np.int8), prepend=0) == 1)
        for s in starts:
            x, y = trial.positions[s, i]
            ax.plot(x, y, marker="X", ms=11, color=WITH_EVENT, mec="black", zorder=7, ls="")
            ax.annotate(f"{trial.ids[i]} stalls, t={trial.t[s]:.0f} s", (x, y), xytext=(0, 10),
                        textcoords="offset points", ha="center", fontsize=8, color=WITH_EVENT, zorder=7)


def figure_legend(fig: MplFigure, extra: list[tuple[str, str]]) -> None:
    """One legend below all panels: robot roles, then ``(label, colour)`` lines."""
    handles = [Line2D([], [], marker="o", ls="", color=c, mec="black", label=r.replace("_", " "))
               for r, c in draw.ROLE_COLOURS.items()]
    handles += [Line2D([], [], color=c, lw=2, label=label) for label, c in extra]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(5, len(handles)), fontsize=8)


def final_formation(ax: Axes, mission: Mission, trial: TrialLog) -> str:
    """The last logged formation and its routing (run.json final_formation, final_alpha)."""
    meta = trial.meta
    positions = np.asarray(meta.get("final_formation") or trial.positions[-1], dtype=float)
    alpha = meta.get("final_alpha")
    if alpha is not None:
        draw.draw_routes(ax, positions, np.asarray(alpha, dtype=float), max_width=3.0)
    draw.draw_formation(ax, mission, positions, labels=True)
    t = meta.get("final_t", float(trial.t[-1]))
    return f"final formation at t = {float(t):.0f} s" + ("" if alpha is not None else " (no routing logged)")


def run_map(run: RunSet, path: Path) -> FigureFile:
    """Fig. 1a/1b: per system, the map, the paths, the final formation and its routes."""
    assert run.mission is not None
    mission = run.mission
    systems = run.systems
    everything = np.concatenate([t.positions.reshape(-1, 2) for t in run.trials])
    probe, ax0 = plt.subplots()
    width, height = draw.crop(ax0, mission, everything)
    plt.close(probe)
    fig, axes = panel_grid(len(systems), width, height)
    legend: list[tuple[str, str]] = []
    for ax, system in zip(axes, systems, strict=True):
        trials = run.of(system)
        draw.draw_map(ax, mission.map)
        draw_goals(ax, mission)
        draw.draw_formation(ax, mission, trials[0].positions[0], labels=False, alpha=0.3)
        legend = trajectories(ax, mission, trials[0], trials[1:])
        when = final_formation(ax, mission, trials[0])
        mark_events(ax, trials[0])
        draw.crop(ax, mission, everything)
        ax.set_title(f"{run.label}, {system}: trial {trials[0].trial}, {when}", fontsize=10)
    figure_legend(fig, legend + [("routing share alpha (arrow width)", "#9467bd")])
    save(fig, path)
    return FigureFile(
        path, f"{run.label}: paths and final formations",
        "Per system: the map, every robot's path in the first trial (the sensing robot's other "
        "trials faint, same colour), the start formation (faint), the final formation and its routing "
        "(arrows from sender to receiver, width = time share alpha, from run.json final_alpha); "
        "orange squares are the map's named locations, the dashed circle the goal, a red cross "
        "where a robot's stall began (paper Fig. 1a/1b).",
    )
