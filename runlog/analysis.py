"""What a report computes from the logs: statistics, profiles over distance and time, pairs.

Everything here is recomputed from ``log.csv`` with :mod:`commsnav.core.metrics`, the same
functions the simulator used to write ``run.json``, so the report and the run agree.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from commsnav.core import metrics
from commsnav.core.arrays import FloatArray
from commsnav.core.errors import CommsnavError
from commsnav.core.mission import Mission
from commsnav.core.mission.loader import load_mission
from commsnav.runlog.reader import TrialLog, read_run

DISTANCE_BIN = 0.5  # m, bins of distance travelled for rate-vs-distance profiles
RATE_TOL = 1e-3  # recomputed and stored rate statistics may differ by the CSV's rounding
TIME_TOL = 1e-6  # s, likewise for time below a_min (plus the samples within ROUNDING of a_min)
ROUNDING = 1e-4  # the CSV's rates are rounded to 5 decimals
MAX_BINS = 100_000  # distance bins of a profile at most (50 km at DISTANCE_BIN)


@dataclass
class RunSet:
    """One RUN_DIR given to ``commsnav report``: its trials and its mission.

    Attributes:
        directory: the directory.
        label: a short name for tables and legends (the mission name, or the directory name
            when two run directories hold the same mission).
        trials: every trial, sorted by system and trial.
        mission: the mission, or None if it could not be loaded (see ``warnings``).
        warnings: things the reader of the report should know.
    """

    directory: Path
    label: str
    trials: list[TrialLog]
    mission: Mission | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def systems(self) -> list[str]:
        """Systems in this run, in a fixed order."""
        order = {"hybrid": 0, "centralized": 1, "distributed": 2}
        return sorted({t.system for t in self.trials}, key=lambda s: (order.get(s, 9), s))

    def of(self, system: str) -> list[TrialLog]:
        """The trials of one system."""
        return [t for t in self.trials if t.system == system]

    @property
    def mission_name(self) -> str:
        """The mission's name as recorded in run.json."""
        return str(self.trials[0].meta.get("mission", self.directory.name))

    @property
    def is_patrol(self) -> bool:
        """Whether the mission is a patrol."""
        return self.mission is not None and self.mission.spec.task.patrol is not None

    @property
    def has_events(self) -> bool:
        """Whether an event (stall, failure) happened in any trial."""
        return any(t.event_flag.any() for t in self.trials)


def load_runs(directories: list[Path]) -> list[RunSet]:
    """Read every run directory and load its mission.

    Raises:
        DataError: a run file is missing or garbled.
    """
    sets = [RunSet(d, d.name, read_run(d)) for d in directories]
    names = [s.mission_name for s in sets]
    for s in sets:
        s.label = s.mission_name if names.count(s.mission_name) == 1 else s.directory.name
        if [x.label for x in sets].count(s.label) > 1:
            s.label = str(s.directory)
        s.mission = _mission_of(s)
        s.warnings += statistics_mismatches(s.trials)
        if any(t.meta.get("collisions_measured") is False for t in s.trials):
            s.warnings.append(f"{s.label}: a deployment: collisions are not measured on robots "
                              "(0 in the tables)")
    return sets


def _mission_of(run: RunSet) -> Mission | None:
    """The run's mission from run.json's mission_file, else the bundled mission of its name."""
    meta = run.trials[0].meta
    errors = []
    for source in (meta.get("mission_file"), meta.get("mission")):
        if not source:
            continue
        try:
            mission = load_mission(str(source), meta.get("overrides") or None)  # a sweep point's values
        except CommsnavError as exc:
            errors.append(str(exc))
            continue
        if meta.get("mission_digest") and mission.digest != meta["mission_digest"]:
            run.warnings.append(f"{run.label}: the mission file {mission.source} changed since the run")
        if mission.ids != run.trials[0].ids:
            errors.append(f"{mission.source}: its robots are not the run's")
            continue
        return mission
    run.warnings.append(f"{run.label}: mission not loaded, map figures skipped ({'; '.join(errors)})")
    return None


def recomputed_outcome(trial: TrialLog, mission: Mission | None = None) -> dict[str, Any] | None:
    """run.json's outcome with the statistics recomputed from log.csv.

    Goal, time to goal and collisions are not in the CSV and come from run.json; the rate
    statistics, duration and the task robot's distance (and, for a patrol whose run.json has
    them, the seconds below a_min by nearest location) are computed from the CSV's samples.
    None when the run has no outcome (interrupted or still running).
    """
    stored = trial.meta.get("outcome")
    if not stored:
        return None
    flows = [
        asdict(metrics.flow_statistics(
            trial.t, trial.rates[:, k], float(trial.a_min[k]), trial.window, lab, _unit(trial, k),
            None if trial.delivered_fps is None or np.isnan(trial.delivered_fps[:, k]).all()
            else trial.delivered_fps[:, k],
        ))
        for k, lab in enumerate(trial.labels)
    ]
    out = {
        **stored,
        "duration": float(trial.t[-1]),
        "sensing_distance": metrics.path_length(trial.positions[:, trial.task_index]),
        "flows": flows,
    }
    if "below_near" in stored and mission is not None and mission.spec.task.patrol is not None:
        out["below_near"] = below_near(trial, mission)
    return out


def _unit(trial: TrialLog, k: int) -> str:
    """The unit of flow k's rate in a trial (frames per slot for a log without units)."""
    return trial.rate_units[k] if k < len(trial.rate_units) else metrics.RATE_UNIT_SLOT


def below_near(trial: TrialLog, mission: Mission) -> dict[str, dict[str, float]]:
    """Per flow, seconds below a_min split by the patrol location nearest to the task robot."""
    from commsnav.core.patrol_metrics import time_below_near

    patrol = mission.spec.task.patrol
    assert patrol is not None
    points = np.array([mission.point(n) for n in patrol.sequence])
    xy = trial.positions[:, trial.task_index]
    return {
        lab: time_below_near(trial.t, trial.rates[:, k], float(trial.a_min[k]), trial.window, xy, points,
                             tuple(patrol.sequence))
        for k, lab in enumerate(trial.labels)
    }


def recomputed_meta(
    trial: TrialLog, system_key: str | None = None, mission: Mission | None = None
) -> dict[str, Any]:
    """A run.json-like dict for :func:`commsnav.cli.summary.summarise`, from the CSV."""
    meta = {**trial.meta, "outcome": recomputed_outcome(trial, mission)}
    if system_key is not None:
        meta["system"] = system_key
    return meta


def statistics_mismatches(trials: list[TrialLog]) -> list[str]:
    """Where the statistics recomputed from log.csv differ from run.json's (beyond rounding).

    The CSV holds rates rounded to 5 decimals; the simulator compared unrounded ones, so a
    sample within rounding of a_min (e.g. 0.49999999 logged as 0.5) may count as below in
    run.json and not in the CSV: such samples widen the tolerance on time below a_min.
    """
    out = []
    for trial in trials:
        stored, again = trial.meta.get("outcome"), recomputed_outcome(trial)
        if not stored or again is None:
            continue
        w = metrics.sample_durations(trial.t) * (trial.t >= trial.window)
        for k, (old, new) in enumerate(zip(stored.get("flows", []), again["flows"], strict=False)):
            near = np.abs(trial.rates[:, k] - trial.a_min[k]) < ROUNDING
            tols = {"mean_rate": RATE_TOL, "min_rate": RATE_TOL,
                    "time_below": TIME_TOL + float(w[near].sum())}
            for key, tol in tols.items():
                a, b = old.get(key), new[key]
                if a is not None and b is not None and math.isfinite(b) and abs(float(a) - b) > tol:
                    out.append(f"{trial.directory}: {key} of {new['flow']} is {b:.4g} in log.csv, "
                               f"{float(a):.4g} in run.json")
    return out


@dataclass(frozen=True)
class Profile:
    """A mean and one-sigma band over trials (or laps) on a grid.

    Attributes:
        x: (B,) grid (bin centres or times).
        mean: (B,) mean over rows.
        sd: (B,) standard deviation over rows.
        count: (B,) rows with a value at each point.
        rows: (R, B) the per-trial (per-lap) values, NaN where absent.
    """

    x: FloatArray
    mean: FloatArray
    sd: FloatArray
    count: FloatArray
    rows: FloatArray

    def where(self, lo: float = -math.inf, hi: float = math.inf) -> FloatArray:
        """Boolean mask of grid points in [lo, hi) that have a mean."""
        return np.asarray((self.x >= lo) & (self.x < hi) & np.isfinite(self.mean), dtype=bool)


def rate_by_distance(
    trials: list[TrialLog], flow: int = 0, bin_width: float = DISTANCE_BIN, min_share: float = 0.5
) -> Profile:
    """Delivered rate against the distance travelled by the task robot, over trials.

    Each trial's post-warm-up samples are averaged in distance bins, weighted by the time
    each sample stands for; the profile is the mean and sd over trials of those bin means,
    where at least ``min_share`` of the trials reach the bin. Bins are widened so that there
    are at most :data:`MAX_BINS` of them.
    """
    dists = [metrics.cumulative_distance(t.positions[:, t.task_index]) for t in trials]
    top = max((float(d[-1]) for d in dists), default=0.0)
    bin_width = max(bin_width, top / MAX_BINS)  # a log of absurd jumps gets coarser bins, not 3 TiB
    edges = np.arange(0.0, top + bin_width, bin_width)
    if len(edges) < 2:
        edges = np.array([0.0, bin_width])
    rows = []
    for trial, d in zip(trials, dists, strict=True):
        keep = trial.t >= trial.window
        w = metrics.sample_durations(trial.t)
        mean, _ = metrics.binned_average(d[keep], trial.rates[keep, flow], edges, w[keep])
        rows.append(mean)
    need = max(1, math.ceil(min_share * len(trials)))
    m, sd, n = metrics.mean_and_band(np.asarray(rows), need)
    return Profile((edges[:-1] + edges[1:]) / 2, m, sd, n, np.asarray(rows))


def rate_by_time(
    trials: list[TrialLog], flow: int = 0, step: float | None = None, min_share: float = 0.5
) -> Profile:
    """Delivered rate against time, over trials (NaN where a trial has ended).

    The mean is drawn where at least ``min_share`` of the trials are still running.
    """
    if step is None:
        step = float(np.median(np.diff(trials[0].t))) if len(trials[0].t) > 1 else 0.1
    top = max(float(t.t[-1]) for t in trials)
    grid = np.arange(0.0, top + step / 2, step)
    rows = []
    for trial in trials:
        r = np.interp(grid, trial.t, trial.rates[:, flow])
        r[(grid < trial.t[0] - 1e-9) | (grid > trial.t[-1] + 1e-9)] = np.nan
        rows.append(r)
    m, sd, n = metrics.mean_and_band(np.asarray(rows), max(1, math.ceil(min_share * len(trials))))
    return Profile(grid, m, sd, n, np.asarray(rows))


def event_intervals(trial: TrialLog) -> list[tuple[float, float]]:
    """When any robot of a trial was stalled or failed, from the log's columns."""
    return metrics.true_intervals(trial.t, trial.event_flag)


def event_description(trial: TrialLog) -> str:
    """The events of a trial in words, from run.json's notices (start notices only)."""
    texts = [str(e.get("event", "")) for e in trial.meta.get("events", []) if isinstance(e, dict)]
    starts = [s.split(": ", 1)[-1] for s in texts if "ended" not in s]
    return "; ".join(starts) or "event (from the stalled/failed columns)"


@dataclass(frozen=True)
class EventPair:
    """The same system with and without an event, from two run directories.

    Attributes:
        system: the system.
        with_event: trials of the run with the event.
        without: trials of the run without it.
        event_label: the run label with the event.
        base_label: the run label without it.
    """

    system: str
    with_event: list[TrialLog]
    without: list[TrialLog]
    event_label: str
    base_label: str


def event_pairs(runs: list[RunSet]) -> list[EventPair]:
    """Pair each system's event run with a run of the same system without events."""
    pairs = []
    for run in runs:
        for system in run.systems:
            trials = run.of(system)
            if not any(t.event_flag.any() for t in trials):
                continue
            base = next(
                (other for other in runs if other is not run and other.of(system)
                 and not any(t.event_flag.any() for t in other.of(system))),
                None,
            )
            if base is not None:
                pairs.append(EventPair(system, trials, base.of(system), run.label, base.label))
    return pairs


@dataclass(frozen=True)
class PatrolLaps:
    """A patrol cut into laps that start at the visit of the first sensing location.

    Attributes:
        profile: rate against distance since the lap's start, over all laps of all trials.
        names: the sequence's location names.
        marks: (distance, name) of each visit within a lap, averaged over laps.
        laps: number of laps (complete or not) in the profile.
        complete: number of laps that came back to the first location.
    """

    profile: Profile
    names: tuple[str, ...]
    marks: list[tuple[float, str]]
    laps: int
    complete: int


def patrol_laps(trials: list[TrialLog], mission: Mission, flow: int = 0,
                bin_width: float = DISTANCE_BIN) -> PatrolLaps:
    """Cut each trial at the visits of the patrol's first location and overlay the laps."""
    patrol = mission.spec.task.patrol
    assert patrol is not None
    points = np.array([mission.point(n) for n in patrol.sequence])
    lap_rows: list[tuple[FloatArray, FloatArray, FloatArray]] = []
    visit_d: dict[int, list[float]] = {}
    complete = 0
    for trial in trials:
        xy = trial.positions[:, trial.task_index]
        visits = metrics.patrol_visits(xy, points, patrol.tolerance)
        starts = [s for s, p in visits if p == 0]
        w = metrics.sample_durations(trial.t)
        for n, s in enumerate(starts):
            e = starts[n + 1] if n + 1 < len(starts) else len(trial.t) - 1
            if not any(s < v <= e for v, _ in visits):
                continue  # the run ended at (or soon after) this visit: not a lap
            complete += n + 1 < len(starts)
            sl = slice(s, e + 1)
            d = metrics.cumulative_distance(xy[sl])
            keep = trial.t[sl] >= trial.window
            lap_rows.append((d[keep], trial.rates[sl, flow][keep], w[sl][keep]))
            for v, p in visits:
                if s <= v <= e and (p != 0 or v == s):  # the next lap's start is not this lap's
                    visit_d.setdefault(p, []).append(float(d[v - s]))
    top = max((float(d[-1]) for d, _, _ in lap_rows if len(d)), default=0.0)
    edges = np.arange(0.0, top + bin_width, bin_width) if top > 0 else np.array([0.0, bin_width])
    rows = [metrics.binned_average(d, r, edges, w)[0] for d, r, w in lap_rows]
    table = np.asarray(rows) if rows else np.full((1, len(edges) - 1), np.nan)
    m, sd, count = metrics.mean_and_band(table, 1)
    profile = Profile((edges[:-1] + edges[1:]) / 2, m, sd, count, table)
    names = tuple(patrol.sequence)
    marks = sorted((float(np.mean(ds)), names[slot]) for slot, ds in visit_d.items())
    return PatrolLaps(profile, names, marks, len(lap_rows), complete)

