"""``commsnav validate``, ``commsnav show`` and ``commsnav schema``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.table import Table

from commsnav.cli import common
from commsnav.cli.common import console
from commsnav.core.mission import Mission, MissionSpec
from commsnav.core.mission.loader import load_mission
from commsnav.runlog import safewrite

MissionArg = Annotated[
    str, typer.Argument(help="Mission file, or the name of a bundled mission (e.g. levine-corner).")
]


def register(app: typer.Typer) -> None:
    """Add the mission commands to the app."""
    app.command("validate")(validate)
    app.command("show")(show)
    app.command("schema")(schema)


def summary(mission: Mission) -> dict[str, Any]:
    """What ``validate`` reports, as plain data."""
    spec = mission.spec
    mean, var = mission.channel().matrices(mission.starts)
    xmin, ymin, xmax, ymax = mission.map.bounds
    out: dict[str, Any] = {
        "mission": spec.name,
        "file": mission.source,
        "digest": mission.digest,
        "map": {
            "name": mission.map.name,
            "bounds": [xmin, ymin, xmax, ymax],
            "size_m": [xmax - xmin, ymax - ymin],
            "free_area_m2": mission.map.free.area,
            "locations": sorted(mission.map.locations),
        },
        "robots": [
            {
                "id": r.id,
                "role": r.role,
                "start": list(r.start),
                "static": r.is_static,
                "radius": r.radius,
                "max_speed": r.max_speed,
            }
            for r in spec.robots
        ],
        "flows": [f.model_dump() for f in spec.flows],
        "task": spec.task.model_dump(exclude_none=True),
        "channel": spec.channel.model_dump(),
        "start_links": {"ids": list(mission.ids), "mean": mean, "std": np.sqrt(var)},
    }
    if mission.map.grid is not None:  # what cleaning the occupancy grid removed (docs/maps.md)
        out["map"]["cleaning"] = mission.map.grid.report.as_dict()
    try:
        from commsnav.cli.routing_view import start_routing
    except ModuleNotFoundError:
        return out
    out["start_routing"] = start_routing(mission, mean, var)
    return out


def validate(
    mission: MissionArg,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Load and check a mission; print its robots, flows, map and start formation's links.

    Exits 2 when the mission or its map is wrong, 3 when the start formation cannot carry
    the flows.
    """
    loaded = load_mission(mission)
    info = summary(loaded)
    routing = info.get("start_routing")
    if as_json:
        common.print_json(info)
    else:
        _print_summary(loaded, info)
    if routing is not None and not routing["feasible"]:
        from commsnav.cli.routing_view import infeasible_error

        raise infeasible_error(loaded, routing)


def _print_summary(mission: Mission, info: dict[str, Any]) -> None:
    spec = mission.spec
    m = info["map"]
    console.print(common.styled((spec.name, "bold"), "  ", spec.description))
    console.print(
        f"map {m['name']}: {m['size_m'][0]:.1f} x {m['size_m'][1]:.1f} m, "
        f"{m['free_area_m2']:.1f} m^2 free, locations: {', '.join(m['locations']) or '-'}"
    )
    if "cleaning" in m:
        c = m["cleaning"]
        console.print(
            f"cleaning: {c['raw_free_m2']:.1f} m^2 free in the image; removed "
            f"{c['slivers_removed_m2']:.2f} m^2 of slivers and {c['islands_removed_m2']:.2f} m^2 "
            f"in {c['islands_removed']} islands; {c['components_kept']} components kept, "
            f"polygon of {c['polygon_vertices']} vertices"
        )
    robots = Table(title="robots", title_justify="left")
    for col in ("id", "role", "start", "static", "radius", "max speed"):
        robots.add_column(col)
    for r in spec.robots:
        robots.add_row(
            r.id,
            r.role,
            f"({r.start[0]:.2f}, {r.start[1]:.2f})",
            str(r.is_static),
            f"{r.radius:.2f}",
            f"{r.max_speed:.2f}",
        )
    console.print(robots)
    flows = Table(title="flows", title_justify="left")
    for col in ("source", "destination", "a_min", "confidence", "load", "bytes/frame"):
        flows.add_column(col)
    frame = spec.simulation.medium.max_payload
    for f in spec.flows:
        share = f.load_fps != "saturate"
        load = f"{f.load_fps:g} frames/s" if share else "saturate"
        unit = "share of the stream" if share else "frames per slot"
        flows.add_row(f.source, f.destination, f"{f.a_min:.2f} ({unit})", f"{f.confidence:.2f}", load,
                      str(frame if f.payload_bytes is None else f.payload_bytes))
    console.print(flows)
    links = Table(title="start formation: expected link rate (± std)", title_justify="left")
    links.add_column("")
    for rid in mission.ids:
        links.add_column(rid, justify="right")
    mean, std = info["start_links"]["mean"], info["start_links"]["std"]
    for i, rid in enumerate(mission.ids):
        cells = ["-" if i == j else f"{mean[i, j]:.2f}±{std[i, j]:.2f}" for j in range(len(mission.ids))]
        links.add_row(rid, *cells)
    console.print(links)
    if "start_routing" in info:
        from commsnav.cli.routing_view import print_routing

        print_routing(mission, info["start_routing"])


def show(
    mission: MissionArg,
    output: Annotated[Path, typer.Option("-o", "--output", parser=common.output_path,
                     help="PNG file to write.")] = Path("mission.png"),
) -> None:
    """Draw a mission: map, locations, robots by role, the task and the start links."""
    from commsnav.cli import draw

    safewrite.check_target(output)
    loaded = load_mission(mission)
    common.refuse_overlap({"-o": output}, {"mission file": Path(loaded.source)})
    fig, ax = draw.new_figure(loaded.map)
    if loaded.map.grid is not None:  # raw and cleaned side by side
        import matplotlib.pyplot as plt

        width, height = fig.get_size_inches()
        plt.close(fig)
        fig, (raw_ax, ax) = plt.subplots(1, 2, figsize=(2 * width, height))
        _draw_raw(raw_ax, loaded)
    draw.draw_map(ax, loaded.map)
    mean, _ = loaded.channel().matrices(loaded.starts)
    lc = draw.draw_links(ax, loaded.starts, mean)
    draw.draw_formation(ax, loaded, loaded.starts)
    task = loaded.spec.task
    extra = []
    if task.goals:
        for goal in task.goals:
            gx, gy = loaded.point(goal.at)
            ax.add_patch(draw.Circle((gx, gy), goal.tolerance, fc="none", ec="#2ca02c", lw=1.5, ls="--"))
            ax.plot(gx, gy, marker="*", ms=12, color="#2ca02c", zorder=6)
        extra.append(("goal (tolerance)", "#2ca02c"))
    if task.patrol:
        route = np.array([loaded.point(name) for name in task.patrol.sequence + task.patrol.sequence[:1]])
        ax.plot(route[:, 0], route[:, 1], ls=":", lw=1.5, color="#8c564b", zorder=2)
        extra.append((f"patrol route x{task.patrol.laps}", "#8c564b"))
    fig.colorbar(lc, ax=ax, label="expected link rate", shrink=0.7)
    draw.role_legend(ax, extra)
    ax.set_title(f"{loaded.spec.name}: start formation and task")
    draw.save(fig, output)
    console.print(f"wrote {output}")


def _draw_raw(ax: Any, mission: Mission) -> None:
    """The raw occupancy grid: free white, the rest grey, what cleaning removed in red."""
    grid = mission.map.grid
    assert grid is not None
    img = np.where(grid.raw[..., None], [1.0, 1.0, 1.0], [0.74, 0.74, 0.74])
    img[grid.raw & ~grid.cleaned] = [0.84, 0.15, 0.16]
    ax.imshow(img, extent=grid.extent, origin="upper", interpolation="nearest")
    xmin, ymin, xmax, ymax = mission.map.bounds
    ax.set_xlim(xmin - 1, xmax + 1)
    ax.set_ylim(ymin - 1, ymax + 1)
    ax.set_aspect("equal")
    r = grid.report.as_dict()
    ax.set_title(f"raw grid; red: removed by cleaning ({r['slivers_removed_m2']:.1f} m^2 "
                 f"slivers, {r['islands_removed']} islands)", fontsize=9)


def schema(
    output: Annotated[
        Path | None, typer.Option("-o", "--output", parser=common.output_path,
                     help="Write to a file instead of stdout.")
    ] = None,
    sweep: Annotated[bool, typer.Option("--sweep", help="The schema of sweep files instead.")] = False,
) -> None:
    """Print the JSON Schema of mission files, or with --sweep of sweep files (for editors)."""
    from commsnav.core.sweep import SweepSpec

    model = SweepSpec if sweep else MissionSpec
    text = json.dumps(model.model_json_schema(), indent=2)
    if output is None:
        common.print_text(text)
    else:
        common.write_text(output, text + "\n")
        console.print(f"wrote {output}")
