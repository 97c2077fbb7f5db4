"""Matplotlib helpers shared by every figure: the map, a formation, its links and routes."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402
from matplotlib.patches import Polygon as MplPolygon  # noqa: E402
from shapely.geometry import MultiPolygon, Polygon  # noqa: E402

from commsnav.core.maps import Map  # noqa: E402
from commsnav.core.mission import Mission  # noqa: E402
from commsnav.runlog import safewrite  # noqa: E402

ROLE_COLOURS = {"access_point": "#d62728", "support": "#1f77b4", "sensing": "#2ca02c"}
RATE_CMAP = "viridis"


def new_figure(the_map: Map, width: float = 9.0) -> tuple[Figure, Axes]:
    """A figure sized to the map's aspect ratio."""
    xmin, ymin, xmax, ymax = the_map.bounds
    aspect = (ymax - ymin + 2) / max(xmax - xmin + 2, 1e-6)
    fig, ax = plt.subplots(figsize=(width, max(3.0, min(width * aspect, 12.0)) + 0.8))
    return fig, ax


def crop(ax: Axes, mission: Mission, points: np.ndarray, pad: float = 1.5) -> tuple[float, float]:
    """Show the part of the map that holds ``points`` (and the goals); returns (width, height)."""
    pts = np.asarray(points).reshape(-1, 2)
    goals = [mission.point(g.at) for g in mission.spec.task.goals or []]
    if goals:
        pts = np.vstack([pts, np.asarray(goals)])
    xmin, ymin, xmax, ymax = mission.map.bounds
    x0, x1 = max(pts[:, 0].min() - pad, xmin - 1), min(pts[:, 0].max() + pad, xmax + 1)
    y0, y1 = max(pts[:, 1].min() - pad, ymin - 1), min(pts[:, 1].max() + pad, ymax + 1)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    return x1 - x0, y1 - y0


def draw_map(ax: Axes, the_map: Map, locations: bool = True) -> None:
    """Free space in white on grey walls, with named locations."""
    xmin, ymin, xmax, ymax = the_map.bounds
    ax.set_facecolor("#bdbdbd")
    polys = list(the_map.free.geoms) if isinstance(the_map.free, MultiPolygon) else [the_map.free]
    for poly in polys:
        if not isinstance(poly, Polygon) or poly.is_empty:
            continue
        ax.add_patch(MplPolygon(np.asarray(poly.exterior.coords), closed=True, fc="white", ec="#555", lw=0.8))
        for ring in poly.interiors:
            ax.add_patch(MplPolygon(np.asarray(ring.coords), closed=True, fc="#bdbdbd", ec="#555", lw=0.8))
    if locations:
        for name, (x, y) in the_map.locations.items():
            ax.plot(x, y, marker="s", ms=5, color="#ff7f0e", zorder=3)
            ax.annotate(name, (x, y), xytext=(4, 4), textcoords="offset points", fontsize=8, color="#b35806")
    ax.set_xlim(xmin - 1, xmax + 1)
    ax.set_ylim(ymin - 1, ymax + 1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def draw_formation(
    ax: Axes, mission: Mission, positions: np.ndarray, labels: bool = True, alpha: float = 1.0
) -> None:
    """Robots as discs of their radius, coloured by role."""
    for robot, (x, y) in zip(mission.spec.robots, positions, strict=True):
        colour = ROLE_COLOURS[robot.role]
        ax.add_patch(Circle((x, y), robot.radius, fc=colour, ec="black", lw=0.6, alpha=alpha, zorder=5))
        if labels:
            ax.annotate(
                robot.id,
                (x, y),
                xytext=(0, -12),
                textcoords="offset points",
                ha="center",
                fontsize=7,
                zorder=6,
            )


def draw_links(ax: Axes, positions: np.ndarray, mean: np.ndarray, threshold: float = 0.05) -> Any:
    """Every link above ``threshold`` as a line coloured by its expected rate."""
    n = len(positions)
    segs, rates = [], []
    for i in range(n):
        for j in range(i + 1, n):
            if mean[i, j] > threshold:
                segs.append([positions[i], positions[j]])
                rates.append(mean[i, j])
    lc = LineCollection(segs, cmap=RATE_CMAP, norm=Normalize(0, 1), linewidths=1.5, zorder=4)
    lc.set_array(np.asarray(rates))
    ax.add_collection(lc)
    return lc


def draw_routes(
    ax: Axes,
    positions: np.ndarray,
    alpha: np.ndarray,
    colour: str = "#9467bd",
    threshold: float = 0.02,
    max_width: float = 6.0,
) -> None:
    """Routing shares alpha_ij^k (summed over flows) as arrows whose width is the share."""
    share = alpha.sum(axis=2) if alpha.ndim == 3 else alpha
    n = len(positions)
    for i in range(n):
        for j in range(n):
            if i != j and share[i, j] > threshold:
                (x0, y0), (x1, y1) = positions[i], positions[j]
                ax.annotate(
                    "",
                    xy=(x1, y1),
                    xytext=(x0, y0),
                    zorder=4,
                    arrowprops={
                        "arrowstyle": "-|>",
                        "color": colour,
                        "alpha": 0.8,
                        "lw": max(0.5, max_width * float(min(share[i, j], 1.0))),
                    },
                )


def role_legend(ax: Axes, extra: Sequence[tuple[str, str]] = ()) -> None:
    """A legend of robot roles (and extra (label, colour) entries)."""
    handles = [
        plt.Line2D([], [], marker="o", ls="", color=c, label=r.replace("_", " "))
        for r, c in ROLE_COLOURS.items()
    ]
    handles += [plt.Line2D([], [], color=c, label=label) for label, c in extra]
    ax.legend(handles=handles, loc="best", fontsize=8, framealpha=0.9)


def save(fig: Figure, path: Path) -> None:
    """Save a figure as PNG to exactly ``path`` and close it."""
    fig.tight_layout()
    write_png(fig, path, dpi=130)


def write_png(fig: Figure, path: Path, **options: Any) -> None:
    """Render a figure to PNG bytes and replace ``path`` with them whole; close the figure.

    The name is used as given (matplotlib would add ``.png`` to a name without a suffix), and
    a failed write leaves the previous file as it was (:func:`commsnav.runlog.safewrite.atomic_write`).

    Raises:
        DataError: the path cannot be written.
    """
    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, format="png", **options)
    finally:
        plt.close(fig)
    safewrite.atomic_write(path, buffer.getvalue())
