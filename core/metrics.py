"""What a run's statistics are, computed from the run log's columns.

The simulator's end-of-run summary and ``commsnav report`` both call these functions on the
same columns of the CSV (time, robot, position, delivered rate per flow), so the two can never
disagree. The delivered rate's first ``window`` seconds are a warm-up (the sliding window is
still filling) and are excluded from the rate statistics.

A flow's rate is in the unit of its ``a_min`` (:func:`rate_unit`): for a stream of a stated
load the share of it that arrives (delivered over offered frames in the window,
``RATE_UNIT_SHARE``), for a backlogged (``saturate``) source the delivered frames per slot
(``RATE_UNIT_SLOT``, the paper's normalised rate, 1.0 a perfect link used all the time).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from commsnav.core.arrays import FloatArray

RATE_TOLERANCE = 1e-5  # the log keeps 5 decimals: a rate this close to a_min meets it
RATE_UNIT_SHARE = "share of the stream"  # delivered over offered frames
RATE_UNIT_SLOT = "frames per slot"  # delivered frames per slot of a backlogged source
RATE_UNITS = (RATE_UNIT_SHARE, RATE_UNIT_SLOT)


def rate_unit(load_fps: float | str | None) -> str:
    """The unit of a flow's rate: a share for a stream of a stated load, else frames per slot."""
    return RATE_UNIT_SLOT if load_fps is None or isinstance(load_fps, str) else RATE_UNIT_SHARE


def flow_label(source: str, destination: str) -> str:
    """The column-name label of a flow, e.g. ``sensing_ap``."""
    return f"{source}_{destination}"


@dataclass(frozen=True)
class FlowStatistics:
    """Delivered-rate statistics of one flow over a run.

    Attributes:
        flow: the flow label.
        a_min: the required rate.
        mean_rate: time-average delivered rate after warm-up.
        min_rate: minimum delivered rate after warm-up.
        time_below: seconds with the delivered rate below a_min, after warm-up.
        fraction_above: share of the post-warm-up time at or above a_min.
        rate_unit: the unit of the rates and of a_min (``RATE_UNITS``).
        mean_delivered_fps: time-average frames per second delivered at the destination after
            warm-up (NaN when the log has no such column).
    """

    flow: str
    a_min: float
    mean_rate: float
    min_rate: float
    time_below: float
    fraction_above: float
    rate_unit: str = RATE_UNIT_SLOT
    mean_delivered_fps: float = float("nan")


def flow_statistics(
    t: FloatArray, rate: FloatArray, a_min: float, warmup: float, flow: str,
    unit: str = RATE_UNIT_SLOT, delivered_fps: FloatArray | None = None,
) -> FlowStatistics:
    """Statistics of one flow's delivered-rate samples ``rate`` taken at times ``t``.

    Each sample stands for the interval up to the next sample (a left Riemann sum), so the
    result does not depend on how often the log was written, only on what it contains.

    Args:
        t: (M,) sample times, s.
        rate: (M,) the flow's rate at each sample, in ``unit``.
        a_min: the required rate, in ``unit``.
        warmup: samples before this time are left out, s.
        flow: the flow's label.
        unit: the unit of ``rate`` and ``a_min`` (``RATE_UNITS``).
        delivered_fps: (M,) frames per second delivered at each sample, if logged.
    """
    t = np.asarray(t, dtype=np.float64)
    rate = np.asarray(rate, dtype=np.float64)
    keep = t >= warmup
    t, rate = t[keep], rate[keep]
    nan = float("nan")
    if len(t) < 2:
        return FlowStatistics(flow, a_min, nan, nan, 0.0, nan, unit)
    dt = np.diff(t)
    r = rate[:-1]
    span = float(dt.sum())
    below = float(dt[r < a_min - RATE_TOLERANCE].sum())
    fps = nan
    if delivered_fps is not None:
        fps = float((np.asarray(delivered_fps, dtype=np.float64)[keep][:-1] * dt).sum() / span)
    return FlowStatistics(
        flow=flow,
        a_min=a_min,
        mean_rate=float((r * dt).sum() / span),
        min_rate=float(rate.min()),
        time_below=below,
        fraction_above=1.0 - below / span,
        rate_unit=unit,
        mean_delivered_fps=fps,
    )


@dataclass(frozen=True)
class FlowFrames:
    """What became of one flow's frames over a run (the medium's ledger at its end).

    Attributes:
        flow: the flow label.
        load_fps: frames per second the source offered, or ``saturate``.
        generated: frames a stream's source offered, or packets that left a backlogged source.
        delivered: frames delivered at the destination.
        queued: frames still queued (at the relays and the stream's source).
        dropped: frames dropped (full queues, retries exhausted, routed back to the source).
        source_dropped: of ``dropped``, the frames a full source queue refused.
        lost: frames lost in the queue of a robot that failed.
    """

    flow: str
    load_fps: float | str
    generated: int
    delivered: int
    queued: int
    dropped: int
    source_dropped: int
    lost: int


def path_length(xy: FloatArray) -> float:
    """Distance travelled along a sampled trajectory (M, 2), or by a team along (M, N, 2)."""
    if len(xy) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=-1).sum())


def cumulative_distance(xy: FloatArray) -> FloatArray:
    """Distance travelled up to each sample of a trajectory (M, 2)."""
    steps = np.linalg.norm(np.diff(xy, axis=0), axis=1) if len(xy) > 1 else np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(steps)])


@dataclass(frozen=True)
class RunOutcome:
    """How a run ended: what ``run.json`` and the summary tables report.

    Attributes:
        task_done: the goals were reached (or every patrol lap completed).
        time_to_goal: simulated seconds until then (NaN if never).
        duration: simulated seconds run.
        collisions: contacts that began during the run.
        sensing_distance: distance travelled by the first task robot, m.
        flows: per-flow delivered-rate statistics.
        frames: per flow, what became of its frames (empty when not counted).
    """

    task_done: bool
    time_to_goal: float
    duration: float
    collisions: int
    sensing_distance: float
    flows: tuple[FlowStatistics, ...]
    frames: tuple[FlowFrames, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON."""
        out = asdict(self)
        out["flows"] = [asdict(f) for f in self.flows]
        out["frames"] = [asdict(f) for f in self.frames]
        return out

    @property
    def min_rate(self) -> float:
        """The lowest delivered rate over all flows."""
        return min((f.min_rate for f in self.flows), default=float("nan"))

    @property
    def time_below(self) -> float:
        """Seconds with any flow below its a_min (upper bound: the sum over flows)."""
        return float(sum(f.time_below for f in self.flows))


def sample_durations(t: FloatArray) -> FloatArray:
    """How long each sample stands for: the interval up to the next sample (0 for the last).

    The same left Riemann convention as :func:`flow_statistics`, so time-weighted averages
    built on it agree with the flow statistics.
    """
    t = np.asarray(t, dtype=np.float64)
    if len(t) == 0:
        return np.zeros(0)
    return np.append(np.diff(t), 0.0)


def binned_average(
    x: FloatArray, y: FloatArray, edges: FloatArray, weights: FloatArray | None = None
) -> tuple[FloatArray, FloatArray]:
    """The weighted mean of ``y`` in bins of ``x``.

    Args:
        x: (M,) the binned quantity, e.g. distance travelled.
        y: (M,) the averaged quantity, e.g. delivered rate.
        edges: (B + 1,) increasing bin edges; bin b is ``edges[b] <= x < edges[b + 1]`` (the
            last bin also holds ``x == edges[-1]``).
        weights: (M,) sample weights, e.g. :func:`sample_durations`; equal when None.

    Returns:
        ``(mean, weight)``, each (B,): the weighted mean in each bin (NaN where the bin has no
        weight) and the total weight in it.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    edges = np.asarray(edges, dtype=np.float64)
    w = np.ones_like(x) if weights is None else np.asarray(weights, dtype=np.float64)
    nbins = len(edges) - 1
    idx = np.searchsorted(edges, x, side="right") - 1
    idx[x == edges[-1]] = nbins - 1
    keep = (idx >= 0) & (idx < nbins) & np.isfinite(y)
    total = np.bincount(idx[keep], weights=w[keep], minlength=nbins)[:nbins]
    summed = np.bincount(idx[keep], weights=(w * y)[keep], minlength=nbins)[:nbins]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(total > 0, summed / np.where(total > 0, total, 1.0), np.nan)
    return mean.astype(np.float64), total.astype(np.float64)


def mean_and_band(rows: FloatArray, min_count: int = 1) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mean and standard deviation over the rows of (R, B) values, ignoring NaN.

    Args:
        rows: one row per trial (or lap), NaN where it has no value.
        min_count: columns with fewer values than this are NaN in the result.

    Returns:
        ``(mean, sd, count)``, each (B,); ``sd`` is the population standard deviation
        (0 for a single value), as the summary tables use.
    """
    rows = np.atleast_2d(np.asarray(rows, dtype=np.float64))
    finite = np.isfinite(rows)
    count = finite.sum(axis=0).astype(np.float64)
    filled = np.where(finite, rows, 0.0)
    ok = count >= max(min_count, 1)
    safe = np.where(count > 0, count, 1.0)
    mean = filled.sum(axis=0) / safe
    var = np.where(finite, (rows - mean) ** 2, 0.0).sum(axis=0) / safe
    nan = np.full(rows.shape[1], np.nan)
    return np.where(ok, mean, nan), np.where(ok, np.sqrt(var), nan), count


def true_intervals(t: FloatArray, flag: npt.NDArray[np.bool_]) -> list[tuple[float, float]]:
    """The time intervals in which a sampled flag is set.

    An interval starts at the first sample with the flag set and ends at the first sample
    after it without (``[start, end)``), or at the last sample if the flag is still set.

    Args:
        t: (M,) increasing sample times.
        flag: (M,) the flag at each sample.

    Returns:
        ``[(start, end), ...]`` in time order.
    """
    t = np.asarray(t, dtype=np.float64)
    f = np.asarray(flag, dtype=bool)
    if len(t) == 0:
        return []
    change = np.flatnonzero(np.diff(f.astype(np.int8)))
    starts = list(change[f[change + 1]] + 1)
    ends = list(change[~f[change + 1]] + 1)
    if f[0]:
        starts.insert(0, 0)
    out = []
    for s in starts:
        e = next((e for e in ends if e > s), None)
        out.append((float(t[s]), float(t[e]) if e is not None else float(t[-1])))
    return out


def patrol_visits(xy: FloatArray, points: FloatArray, tolerance: FloatArray | float) -> list[tuple[int, int]]:
    """When a patrolling robot visits each point of its sequence, in order.

    The simulator's rule (``commsnav.core.mission.task``): the robot heads for the next point of
    the sequence, which counts as visited at the first sample within its tolerance; then the
    one after it, cyclically.

    Args:
        xy: (M, 2) the robot's sampled positions.
        points: (P, 2) the patrol sequence.
        tolerance: distance within which a point is reached (scalar or (P,)).

    Returns:
        ``[(sample index, point index), ...]`` of every visit in time order.
    """
    xy = np.asarray(xy, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64)
    tol = np.broadcast_to(np.asarray(tolerance, dtype=np.float64), (len(pts),))
    visits: list[tuple[int, int]] = []
    nxt, start = 0, 0
    while start < len(xy) and len(pts):
        near = np.flatnonzero(np.linalg.norm(xy[start:] - pts[nxt], axis=1) <= tol[nxt])
        if len(near) == 0:
            break
        hit = start + int(near[0])
        visits.append((hit, nxt))
        nxt, start = (nxt + 1) % len(pts), hit + 1
    return visits
