"""An animated GIF of a run: robots moving, links by rate and routing, the rate below.

Frames are subsampled (``FRAME_STEP`` s of simulated time each, at most ``MAX_FRAMES``) and
drawn at a small dpi with blitting (the map and axes are drawn once, only the moving artists
per frame), then written by pillow, so a 200 s run takes seconds. An MP4 is written too when
``ffmpeg`` is on the PATH.
"""

from __future__ import annotations

import io
import math
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from PIL import Image

from commsnav.cli import draw
from commsnav.cli.draw import crop
from commsnav.cli.report_figures import ROBOT_COLOURS, WITH_EVENT, FigureFile, draw_goals
from commsnav.core import safeio
from commsnav.core.arrays import FloatArray, IntArray
from commsnav.core.mission import Mission
from commsnav.runlog import safewrite
from commsnav.runlog.analysis import event_intervals
from commsnav.runlog.reader import TrialLog

FRAME_STEP = 0.5  # s of simulated time per frame (2 frames per simulated second)
MAX_FRAMES = 300
PLAYBACK_FPS = 10
DPI = 72
LINK_THRESHOLD = 0.05  # links with a lower expected rate are not drawn
Progress = Callable[[int, int], None]


def frame_indices(t: FloatArray, step: float = FRAME_STEP, max_frames: int = MAX_FRAMES) -> IntArray:
    """Indices of the logged rounds to draw: every ``step`` s, at most ``max_frames``, the last included."""
    if len(t) < 2:
        return np.zeros(1, dtype=np.int64)
    dt = float(np.median(np.diff(t)))
    stride = max(1, int(round(step / dt)), math.ceil(len(t) / max_frames))
    idx = np.arange(0, len(t), stride)
    if idx[-1] != len(t) - 1:
        idx = np.append(idx[: max_frames - 1], len(t) - 1)
    return idx


def link_segments(
    positions: FloatArray, mean: FloatArray, alpha: FloatArray
) -> tuple[list[list[FloatArray]], list[float], list[float]]:
    """Segments, expected rates and routing shares (both directions, all flows) of the links."""
    share = alpha.sum(axis=2)
    segs, rates, widths = [], [], []
    n = len(positions)
    for i in range(n):
        for j in range(i + 1, n):
            if mean[i, j] > LINK_THRESHOLD:
                segs.append([positions[i], positions[j]])
                rates.append(float(mean[i, j]))
                widths.append(0.6 + 6.0 * float(min(share[i, j] + share[j, i], 1.0)))
    return segs, rates, widths


def render(
    fig: Figure, animated: list[Artist], update: Callable[[int], list[Artist]], count: int,
    progress: Progress | None,
) -> list[Image.Image]:
    """Every frame as an image: the static background drawn once, the moving artists blitted."""
    canvas = fig.canvas
    assert isinstance(canvas, FigureCanvasAgg)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for n in range(count):
        update(n)
        canvas.restore_region(background)
        for artist in animated:
            fig.draw_artist(artist)
        images.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy()))
        if progress is not None:
            progress(n + 1, count)
    return images


def write_mp4(ffmpeg: str, images: list[Image.Image], path: Path) -> str | None:
    """Encode frames as an MP4 by piping raw RGB to ffmpeg; returns ffmpeg's complaint, if any."""
    width, height = images[0].size
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s",
           f"{width}x{height}", "-r", str(PLAYBACK_FPS), "-i", "-", "-vf",
           "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p", str(path)]
    frames = b"".join(im.tobytes() for im in images)
    with tempfile.TemporaryDirectory(prefix="commsnav-mp4-") as scratch:
        out = Path(scratch) / "animation.mp4"
        cmd[-1] = str(out)
        proc = subprocess.run(cmd, input=frames, capture_output=True, check=False)
        if proc.returncode != 0 or not out.is_file():
            return proc.stderr.decode(errors="replace").strip() or f"exit code {proc.returncode}"
        safewrite.atomic_write(path, safeio.read_regular(out, safeio.LIMITS["log"]))
    return None


def animate_trial(
    mission: Mission, trial: TrialLog, path: Path, progress: Progress | None = None
) -> list[FigureFile]:
    """Write ``path`` (GIF), and the same as MP4 when ffmpeg is available.

    Args:
        mission: the run's mission (map, radii, channel model).
        trial: the trial to animate (routes.csv is read for the routing).
        path: the GIF to write.
        progress: called with (frames done, frames) while saving.

    Raises:
        DataError: routes.csv is missing or garbled.
    """
    routes = trial.routes()
    frames = frame_indices(trial.t)
    n, k = len(trial.ids), len(trial.labels)
    pos = trial.positions[frames]
    mean, _ = mission.channel().matrices_batch(pos)
    alphas = [routes.at(float(trial.t[f]), n, k) for f in frames]

    fig = plt.figure(figsize=(8.0, 6.4), dpi=DPI)
    grid = fig.add_gridspec(2, 1, height_ratios=(3.2, 1.0))
    ax, strip = fig.add_subplot(grid[0]), fig.add_subplot(grid[1])
    draw.draw_map(ax, mission.map)
    draw_goals(ax, mission)
    crop(ax, mission, trial.positions, pad=1.0)
    trails = [ax.plot([], [], "-", color=ROBOT_COLOURS[i % len(ROBOT_COLOURS)], lw=0.9, alpha=0.7,
                      zorder=3)[0] for i in range(n)]
    discs = []
    for i, robot in enumerate(mission.spec.robots):
        disc = Circle(tuple(pos[0, i]), robot.radius * 1.6, fc=draw.ROLE_COLOURS[robot.role], ec="black",
                      lw=0.6, zorder=6)
        ax.add_patch(disc)
        discs.append(disc)
    links = LineCollection([], cmap=draw.RATE_CMAP, norm=Normalize(0, 1), zorder=4)
    ax.add_collection(links)
    bar = fig.colorbar(links, ax=ax, shrink=0.7, pad=0.01)
    bar.set_label("link: expected rate (colour), routing share (width)", fontsize=8)
    title = ax.set_title("", fontsize=10)

    rate = trial.rates[:, 0]
    strip.plot(trial.t, rate, "-", color="#bbbbbb", lw=0.8)
    shown, = strip.plot([], [], "-", color="#1f77b4", lw=1.2, label=f"delivered rate {trial.labels[0]}")
    strip.axhline(float(trial.a_min[0]), color="black", ls="--", lw=1.0, label=f"a_min {trial.a_min[0]:g}")
    for n_span, (a, b) in enumerate(event_intervals(trial)):
        strip.axvspan(a, b, color=WITH_EVENT, alpha=0.2, lw=0, label="event" if n_span == 0 else None)
    cursor = strip.axvline(0.0, color="#d62728", lw=1.0)
    strip.set_xlim(float(trial.t[0]), float(trial.t[-1]))
    strip.set_ylim(-0.02, 1.05)
    strip.set_xlabel("time (s)")
    strip.set_ylabel("rate")
    strip.legend(loc="lower right", fontsize=7, ncol=3)
    strip.grid(alpha=0.3)
    fig.tight_layout()

    def update(n_frame: int) -> list[Artist]:
        f = int(frames[n_frame])
        for i in range(n):
            trails[i].set_data(trial.positions[: f + 1, i, 0], trial.positions[: f + 1, i, 1])
            discs[i].set_center(tuple(pos[n_frame, i]))
            halted = bool(trial.stalled[f, i] or trial.failed[f, i])
            discs[i].set_edgecolor(WITH_EVENT if halted else "black")
            discs[i].set_linewidth(2.5 if halted else 0.6)
        segs, rates, widths = link_segments(pos[n_frame], mean[n_frame], alphas[n_frame])
        links.set_segments(segs)
        links.set_array(np.asarray(rates))
        links.set_linewidth(widths)
        shown.set_data(trial.t[: f + 1], rate[: f + 1])
        cursor.set_xdata([trial.t[f], trial.t[f]])
        title.set_text(f"{trial.meta.get('mission', '')} {trial.system} trial {trial.trial}: "
                       f"t = {trial.t[f]:.1f} s, rate {rate[f]:.2f}")
        return [*trails, *discs, links, shown, cursor, title]

    animated = update(0)
    for artist in animated:
        artist.set_animated(True)
    images = render(fig, animated, update, len(frames), progress)
    plt.close(fig)
    written = [path]
    gif = io.BytesIO()
    images[0].save(gif, format="GIF", save_all=True, append_images=images[1:],
                   duration=int(1000 / PLAYBACK_FPS), loop=0)
    safewrite.atomic_write(path, gif.getvalue())
    ffmpeg = shutil.which("ffmpeg")
    problem = None
    if ffmpeg:
        problem = write_mp4(ffmpeg, images, path.with_suffix(".mp4"))
        if problem is None:
            written.append(path.with_suffix(".mp4"))
    span = FRAME_STEP if len(frames) < 2 else float(trial.t[frames[1]] - trial.t[frames[0]])
    caption = (f"{trial.system}, trial {trial.trial}: the robots moving (trails), each link coloured "
               f"by the channel model's expected rate at the logged positions and as wide as its "
               f"routing share (routes.csv, both directions, all flows); below, the delivered rate "
               f"with a cursor; a stalled or failed robot has a thick red rim. One frame per "
               f"{span:.1f} s of simulated time, {len(frames)} frames "
               f"at {PLAYBACK_FPS} fps." + (f" (MP4 not written: ffmpeg said {problem})" if problem else ""))
    return [FigureFile(p, f"{trial.meta.get('mission', '')} {trial.system}: animation ({p.suffix[1:]})",
                       caption) for p in written]
