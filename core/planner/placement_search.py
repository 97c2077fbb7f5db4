"""The placement search: stations that serve a run of the patrol route, with little travel.

A run is a range of consecutive route samples (:mod:`.placement`). :meth:`PlacementSearch.find`
looks for a placement that serves it:

1. seeds: the placements passed in (e.g. the previous run's), the supports where they are
   (``origins``) and at their starts, k relays (k = 1..M) at the corners of, and evenly
   spaced along, the shortest path from the flows' static end to the run's farthest sample
   with the other supports where they are, and combinations of named-location candidates
   when there are few; every seed is *repaired* first (a station not clear of the run's
   route, or too close to another station, moves to the nearest candidate that is);
2. if no seed serves the run, a compass *climb* from the best seeds on the lowest routing
   slack over the run's coarse samples: one station at a time moves to the candidate
   nearest to the point ``step`` metres away in one of 8 directions; the first move that
   raises the lowest slack over the hardest samples, and then over all coarse ones, is
   taken; the step halves from ``CLIMB_STEP`` to ``CANDIDATE_SPACING`` when none does.

:meth:`PlacementSearch.descend` then lowers the travel of a serving placement: it moves one
station at a time to the cheapest candidate (by its robot's shortest-path metres from where
it was) that keeps the placement serving, re-assigns the robots (Hungarian), and repeats.

Feasibility is decided lazily: a few recently failing samples, then one sample per metre
and every route vertex, then all samples, each with one batched channel evaluation
(``matrices_batch``) and the exact cheap checks (:func:`feasible_batch`). A placement is
accepted only after the check of all samples. The search uses no randomness.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from commsnav.core.arrays import BoolArray, FloatArray, IntArray
from commsnav.core.planner.budget import Budget
from commsnav.core.planner.goal import path_corners, point_at, relay_arcs, shortest_path
from commsnav.core.planner.patrol_route import PATH_TOL, Geodesics, PatrolRoute
from commsnav.core.planner.placement import (
    CANDIDATE_SPACING,
    Clearance,
    Unserved,
    leader_separation,
)
from commsnav.core.planner.validity import Validity
from commsnav.core.routing.solver import feasible_batch

COARSE_STEP = 1.0  # m; the second stage of the lazy check
CLIMB_STEP = 2.0  # m; the climb's first step
CLIMB_SEEDS = 2  # seeds climbed from
NAMED_SEEDS = 64  # combinations of named-location candidates tried at most
_WORK = 8  # samples per batch of a threshold test (and seeds are first scored on)
DESCENT_GAIN = 0.05  # m; a descent move must save this much travel
CLIMB_GAIN = 1e-4  # a climb move must raise the lowest slack by this much
_FRONT = 16  # recently failing samples checked first
_ANGLES = np.arange(8) * (np.pi / 4)
DIRECTIONS = np.stack([np.cos(_ANGLES), np.sin(_ANGLES)], axis=1)

Choice = tuple[int, ...]  # candidate index per support robot
Ranges = list[tuple[int, int]]  # runs of samples, (first, last) each


class PlacementSearch:
    """Placement search over a fixed candidate set (see the module docstring).

    Attributes:
        points: (P, 2) the lap's samples, then the approach's.
        arc: (P,) distance of every sample along the lap (or the approach), m.
        lap: number of lap samples (the approach's samples follow).
        evaluations: feasibility evaluations so far.
        budget: after its deadline a climb gives up (no placement found).
        finish_by: after this budget's deadline a descent stops improving.
    """

    def __init__(self, validity: Validity, route: PatrolRoute, support: tuple[int, ...],
                 candidates: FloatArray, budget: Budget) -> None:
        """Precompute what every evaluation shares.

        Args:
            validity: the mission's validity checker (channel, solver, margin).
            route: the patrol route and its samples.
            support: indices of the support robots.
            candidates: (C, 2) candidate stations.
            budget: the time budget after which searches stop improving.
        """
        mission = validity.mission
        self.v, self.route, self.support, self.cand = validity, route, support, candidates
        self.budget = self.finish_by = budget
        self.points = np.concatenate([route.samples, route.approach_samples])
        self.lap = len(route.samples)
        self._vertex = np.concatenate([route.vertex, route.approach_vertex])
        self.arc = np.concatenate([route.sample_arc, route.approach_arc])
        self.base = mission.starts.copy()
        self.clearance = Clearance(candidates, self.points, np.array([self.lap]),
                                   leader_separation(validity, support))
        radius = np.array([r.radius for r in mission.spec.robots])
        sep = max(mission.spec.planner.safe_distance, 2 * float(radius[list(support)].max()))
        self.sep_ok = np.linalg.norm(candidates[:, None] - candidates[None], axis=2) >= sep
        self.evaluations = 0
        self._front: list[int] = []
        self._distances: dict[tuple[float, float], FloatArray] = {}
        self._region = mission.map.eroded(float(validity.radius.max()) + PATH_TOL)
        self._geodesics = Geodesics(self._region)
        statics = [i for i in range(len(self.base)) if i not in mission.mobile]
        ends = [f.destination for f in validity.solver.spec.flows if f.destination in statics]
        self._anchor = self.base[ends[0] if ends else statics[0]] if statics else None
        self.starts = self.nearest_choice(self.base[list(support)])
        self._anchor_to: FloatArray | None = None

    # -- evaluations ----------------------------------------------------------------------

    def formations(self, stations: FloatArray, idx: IntArray) -> FloatArray:
        """Formations (B, N, 2) with the supports at ``stations``, the robot at samples idx."""
        f = np.repeat(self.base[None], len(idx), axis=0)
        f[:, list(self.support)] = stations
        f[:, self.route.robot] = self.points[idx]
        return f

    def first_failure(self, choice: Choice, idx: IntArray) -> int | None:
        """The first sample of ``idx`` whose routing is infeasible, None if all are feasible."""
        if len(idx) == 0:
            return None
        self.evaluations += 1
        means, variances = self.v.channel.matrices_batch(self.formations(self.cand[list(choice)],
                                                                         idx))
        ok = feasible_batch(self.v.solver, means, variances, self.v.margin, stop_early=True)
        bad = np.flatnonzero(~ok)
        return int(idx[bad[0]]) if bad.size else None

    def slacks(self, stations: FloatArray, idx: IntArray) -> FloatArray:
        """Routing slack s (SOCP) at the samples idx; -inf where the solver fails."""
        means, variances = self.v.channel.matrices_batch(self.formations(stations, idx))
        out = np.array([self.v.solver.solve(m, var, self.v.margin).slack
                        for m, var in zip(means, variances, strict=True)])
        return np.where(np.isfinite(out), out, -np.inf)

    def lowest(self, choice: Choice, idx: IntArray) -> float:
        """The exact lowest slack over samples idx, solved at the coarse ones only.

        The SOCP at the coarse samples gives a candidate lowest; the cheap checks confirm
        that every other sample is at least that high (else it is solved there too).
        """
        coarse = self.coarse(idx)
        stations = self.cand[list(choice)]
        low = float(self.slacks(stations, coarse).min())
        rest = np.setdiff1d(idx, coarse)
        while len(rest):
            means, variances = self.v.channel.matrices_batch(self.formations(stations, rest))
            ok = feasible_batch(self.v.solver, means, variances, low, stop_early=True)
            if ok.all():
                break
            k = int(np.flatnonzero(~ok)[0])
            low = min(low, float(self.slacks(stations, rest[k:k + 1])[0]))
            rest = rest[k + 1:]
        return low

    def low(self, choice: Choice, idx: IntArray) -> float:
        """The lowest slack of a placement over samples idx (-inf if not separated)."""
        if not self.separated(choice):
            return -math.inf
        self.evaluations += 1
        return float(self.slacks(self.cand[list(choice)], idx).min())

    def separated(self, choice: Choice) -> bool:
        """Whether the stations keep the robots' separation from one another."""
        c = list(choice)
        return bool(self.sep_ok[np.ix_(c, c)].sum() == len(c) ** 2 - len(c))

    def serves(self, choice: Choice, idx: IntArray, coarse: IntArray) -> bool:
        """Lazy feasibility: recent failures, then the coarse samples, then all of ``idx``.

        The caller checks that the stations are clear of the route and separated.
        """
        members = set(idx.tolist())
        front = np.array([s for s in self._front if s in members], dtype=np.int64)
        for stage in (front, coarse, idx):
            fail = self.first_failure(choice, stage)
            if fail is not None:
                self._remember(fail)
                return False
        return True

    def _remember(self, sample: int) -> None:
        if sample in self._front:
            self._front.remove(sample)
        self._front = [sample, *self._front][:_FRONT]

    def samples(self, first: int, last: int) -> IntArray:
        """The sample indices of a run."""
        return np.arange(first, last + 1, dtype=np.int64)

    def coarse(self, idx: IntArray) -> IntArray:
        """One sample per COARSE_STEP metres of the run, its ends and every route vertex."""
        step = np.floor(self.arc[idx] / COARSE_STEP)
        keep = np.concatenate([[True], np.diff(step) > 0]) | self._vertex[idx]
        keep[-1] = True
        return np.asarray(idx[keep], dtype=np.int64)

    # -- the search -----------------------------------------------------------------------

    def scope(self, ranges: Ranges) -> tuple[IntArray, IntArray, BoolArray]:
        """The samples, coarse samples and clear candidates of some runs (first, last)."""
        idx = np.concatenate([self.samples(a, b) for a, b in ranges])
        coarse = np.concatenate([self.coarse(self.samples(a, b)) for a, b in ranges])
        allowed = np.logical_and.reduce([self.clearance.allowed(a, b) for a, b in ranges])
        return idx, coarse, np.asarray(allowed)

    def fits(self, choice: Choice, allowed: BoolArray) -> bool:
        """Whether the stations are clear of the route (``allowed``) and separated."""
        return bool(allowed[list(choice)].all()) and self.separated(choice)

    def find(self, ranges: Ranges, origins: FloatArray, seeds: list[Choice]
             ) -> Choice | Unserved:
        """A placement serving the runs (not yet descended), or the best failure.

        Args:
            ranges: the runs to serve, (first sample, last sample) each.
            origins: (M, 2) where the supports are before moving to their stations.
            seeds: extra seed choices (candidate index per support).
        """
        idx, coarse, allowed = self.scope(ranges)
        travel = self.travel(origins)
        pool = [self.repair(self.assign(s, travel), allowed)
                for s in seeds + self._seeds(idx, origins, travel, allowed)]
        unique = sorted({p for p in pool if p is not None}, key=lambda s: self.cost(s, travel))
        for s in unique:
            if self.serves(s, idx, coarse):
                return s
            if self.budget.expired("placement"):
                break
        if not unique:
            return Unserved(self.starts, int(idx[-1]), self.budget.expired("placement"))
        hard = np.unique(np.concatenate([
            coarse[np.linspace(0, len(coarse) - 1, min(len(coarse), _WORK)).astype(np.int64)],
            np.array([s for s in self._front if s in set(idx.tolist())], dtype=np.int64)]))
        ranked = sorted(unique, key=lambda s: -self.low(s, hard))
        best: Unserved | None = None
        for s in ranked[:CLIMB_SEEDS]:
            got = self.climb(s, ranges, moves=None)
            if not isinstance(got, Unserved):
                return got
            best = got if best is None else best
            if got.timed_out:
                break
        assert best is not None
        return best

    def climb(self, choice: Choice, ranges: Ranges, moves: int | None = None
              ) -> Choice | Unserved:
        """The compass climb of the module docstring, from ``choice``, at most ``moves`` moves.

        A move is first tested on the hardest samples, then on all coarse ones, as
        "is s above the current lowest slack?" (cheap exact checks, the SOCP only when they
        cannot decide, stopping at the first sample that is not); only an accepted move has
        its slacks solved.

        Returns:
            A placement serving the runs, or the best placement found (with its worst
            coarse sample) once no move helps, the budget is spent or ``moves`` were made.
        """
        idx, coarse, allowed = self.scope(ranges)
        members = set(idx.tolist())
        coarse = np.unique(np.concatenate([coarse, np.array(
            [f for f in self._front if f in members], dtype=np.int64)])).astype(np.int64)
        start = self.repair(choice, allowed)
        if start is None:
            return Unserved(choice, int(idx[-1]))
        choice = start
        s = self.slacks(self.cand[list(choice)], coarse)
        step, made, late = CLIMB_STEP, 0, False
        while not (late := self.budget.expired("placement")):
            low = float(s.min())
            if low >= self.v.margin:
                if self.serves(choice, idx, coarse):
                    return choice
                coarse = np.unique(np.concatenate([coarse, self._front[:1]])).astype(np.int64)
                s = self.slacks(self.cand[list(choice)], coarse)
                continue
            hardest = coarse[np.argsort(s, kind="stable")]
            worst = self.points[hardest[0]]
            order = np.argsort(np.linalg.norm(self.cand[list(choice)] - worst, axis=1),
                               kind="stable")
            moved = self._move(choice, order, step, allowed, hardest, low + CLIMB_GAIN)
            if moved is None:
                step /= 2.0
                if step < CANDIDATE_SPACING - 1e-9:
                    break
                continue
            choice = moved
            s = self._slacks_after(choice, coarse, s)
            made += 1
            if moves is not None and made >= moves:
                break
        return Unserved(choice, int(coarse[int(np.argmin(s))]), late)

    def _slacks_after(self, choice: Choice, coarse: IntArray, before: FloatArray) -> FloatArray:
        """Slacks of a new placement at the coarse samples, solved where they matter.

        The SOCP at the 2 * _WORK samples that were hardest before; if every other sample
        is at least as high as their lowest (cheap checks), the lowest is exact and the
        others keep their old values (only their order is used); else all are solved.
        """
        order = np.argsort(before, kind="stable")
        head, rest = order[:2 * _WORK], order[2 * _WORK:]
        out = before.copy()
        out[head] = self.slacks(self.cand[list(choice)], coarse[head])
        low = float(out[head].min())
        if len(rest) and not self.above(choice, coarse[rest], low):
            return self.slacks(self.cand[list(choice)], coarse)
        out[rest] = np.maximum(out[rest], low)
        return out

    def above(self, choice: Choice, idx: IntArray, level: float) -> bool:
        """Whether s >= level at every sample of idx (in order; stops at the first not)."""
        if not self.separated(choice):
            return False
        self.evaluations += 1
        for lo in range(0, len(idx), _WORK):  # small batches: most trials fail early
            part = idx[lo:lo + _WORK]
            means, variances = self.v.channel.matrices_batch(
                self.formations(self.cand[list(choice)], part))
            if not feasible_batch(self.v.solver, means, variances, level, stop_early=True).all():
                return False
        return True

    def _move(self, choice: Choice, order: IntArray, step: float, allowed: BoolArray,
              hardest: IntArray, level: float) -> Choice | None:
        """The first compass move that lifts every coarse sample above ``level``."""
        seen: set[Choice] = set()
        for slot in order:
            for d in DIRECTIONS:
                c = self._toward(choice, int(slot), self.cand[choice[slot]] + step * d, allowed)
                if c is None:
                    continue
                trial = choice[:slot] + (c,) + choice[slot + 1:]
                if trial in seen:
                    continue
                seen.add(trial)
                if self.above(trial, hardest, level):
                    return trial
                if self.budget.expired("placement"):
                    return None
        return None

    def _toward(self, choice: Choice, slot: int, target: FloatArray, allowed: BoolArray
                ) -> int | None:
        """The candidate nearest to ``target`` that could replace station ``slot``."""
        others = [c for j, c in enumerate(choice) if j != slot]
        ok = allowed & self.sep_ok[:, others].all(axis=1)
        ok[choice[slot]] = False
        pool = np.flatnonzero(ok)
        if pool.size == 0:
            return None
        return int(pool[int(np.argmin(np.linalg.norm(self.cand[pool] - target, axis=1)))])

    def descend(self, choice: Choice, ranges: Ranges, origins: FloatArray) -> Choice:
        """Move stations to cheaper candidates while the placement serves the runs.

        Per station, the candidates cheaper for its robot are sorted by that travel and
        bisected for the cheapest that keeps the placement serving (serving is roughly
        monotone in how far a station is pulled back); repeated until no station moves.
        """
        idx, coarse, allowed = self.scope(ranges)
        travel = self.travel(origins)
        choice = self.assign(choice, travel)
        improved = True
        while improved and not self.finish_by.expired("placement"):
            improved = False
            for slot in np.argsort(-travel[np.arange(len(choice)), list(choice)]):
                here = travel[slot, choice[slot]]
                cheaper = np.flatnonzero(allowed & (travel[slot] < here - DESCENT_GAIN))
                cheaper = cheaper[np.argsort(travel[slot, cheaper], kind="stable")]
                lo, hi, found = 0, len(cheaper) - 1, None
                while lo <= hi and not self.finish_by.expired("placement"):
                    mid = (lo + hi) // 2
                    trial = choice[:slot] + (int(cheaper[mid]),) + choice[slot + 1:]
                    if self.separated(trial) and self.serves(trial, idx, coarse):
                        found, hi = trial, mid - 1
                    else:
                        lo = mid + 1
                if found is not None:
                    choice, improved = self.assign(found, travel), True
                    break
        return choice

    # -- seeds, repair, travel ------------------------------------------------------------

    def repair(self, choice: Choice, allowed: BoolArray) -> Choice | None:
        """Stations not clear of the run, or too close to another, moved to the nearest fit."""
        out = list(choice)
        good = [j for j, c in enumerate(choice) if allowed[c]]
        used: list[int] = []
        for slot in good + [j for j in range(len(choice)) if j not in good]:
            c = out[slot]
            if allowed[c] and all(self.sep_ok[c, u] for u in used):
                used.append(c)
                continue
            ok = allowed & self.sep_ok[:, used].all(axis=1) if used else allowed.copy()
            pool = np.flatnonzero(ok)
            if pool.size == 0:
                return None
            out[slot] = int(pool[int(np.argmin(np.linalg.norm(self.cand[pool] - self.cand[c],
                                                               axis=1)))])
            used.append(out[slot])
        return tuple(out)

    def nearest_choice(self, points: FloatArray) -> Choice:
        """The nearest candidate to every point."""
        return tuple(int(np.argmin(np.linalg.norm(self.cand - p, axis=1))) for p in points)

    def travel(self, origins: FloatArray) -> FloatArray:
        """(M, C) shortest-path metres from every origin to every candidate (cached)."""
        rows = []
        for o in np.asarray(origins, dtype=np.float64):
            key = (float(o[0]), float(o[1]))
            if key not in self._distances:
                self._distances[key] = self._geodesics.distances(o, self.cand, "candidates")
            rows.append(self._distances[key])
        return np.stack(rows)

    def cost(self, choice: Choice, travel: FloatArray) -> float:
        """Total travel of a choice."""
        return float(travel[np.arange(len(choice)), list(choice)].sum())

    def assign(self, choice: Choice, travel: FloatArray) -> Choice:
        """The same stations, robots re-assigned to them with the least total travel."""
        cost = travel[:, list(choice)]
        rows, cols = linear_sum_assignment(np.where(np.isfinite(cost), cost, 1e9))
        out = [0] * len(choice)
        for r, c in zip(rows, cols, strict=True):
            out[r] = choice[c]
        return tuple(out)

    def _seeds(self, idx: IntArray, origins: FloatArray, travel: FloatArray,
               allowed: BoolArray) -> list[Choice]:
        m = len(self.support)
        here = self.nearest_choice(origins)
        seeds = [here, self.starts]
        if self._anchor is not None:
            if self._anchor_to is None:  # metres from the anchor, at one sample per metre
                every = np.concatenate([self.coarse(self.samples(0, self.lap - 1)), self.coarse(
                    self.samples(self.lap, len(self.points) - 1))])
                self._anchor_to = np.full(len(self.points), -np.inf)
                self._anchor_to[every] = self._geodesics.distances(self._anchor,
                                                                   self.points[every])
            far = self.points[idx][int(np.argmax(self._anchor_to[idx]))]
            path = shortest_path(self._region, self._anchor, far)
            length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
            corners = path_corners(path)
            for k in range(1, m + 1):
                for arcs in relay_arcs(length, corners, k):
                    seeds.append(self._with_relays(here, point_at(path, arcs), travel, allowed))
            seeds.extend(self._extensions(here, int(idx[0]), far, travel, allowed))
        mission = self.v.mission
        named = sorted(set(self.nearest_choice(np.array([mission.point(n) for n in
                                                         sorted(mission.map.locations)]))))
        if len(named) >= m and math.comb(len(named), m) <= NAMED_SEEDS:
            seeds.extend(tuple(c) for c in itertools.combinations(named, m))
        return seeds

    def _extensions(self, here: Choice, first: int, far: FloatArray, travel: FloatArray,
                    allowed: BoolArray) -> list[Choice]:
        """The chain of ``here`` extended towards ``far`` by the supports it can spare.

        A support is spared when, with the patrol robot at the run's first sample, the
        routing still meets the margin without it (its links gone); the spared ones
        (k = 1 .. all of them) go evenly along the shortest path to ``far`` from the
        station of a needed support (or the anchor) nearest to it.
        """
        assert self._anchor is not None
        f = self.formations(self.cand[list(here)], np.array([first]))[0]
        busy: list[int] = []
        idle: list[int] = []
        for j, i in enumerate(self.support):
            g = f.copy()
            g[i] = f[i] + 1e6  # out of every link's reach
            (idle if self.v.route(g).slack >= self.v.margin else busy).append(j)
        if not idle:
            return []
        ends = np.vstack([self._anchor[None], self.cand[[here[j] for j in busy]]])
        near = ends[int(np.argmin(self._geodesics.distances(far, ends)))]
        path = shortest_path(self._region, near, far)
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        out = []
        for k in range(1, len(idle) + 1):
            for arcs in relay_arcs(length, path_corners(path), k):
                out.append(self._with_relays(here, point_at(path, arcs), travel, allowed,
                                             idle))
        return out

    def _with_relays(self, here: Choice, points: FloatArray, travel: FloatArray,
                     allowed: BoolArray, movable: list[int] | None = None) -> Choice:
        """``here``, the supports cheapest to move (of ``movable``) at the points' nearest fits."""
        pool = np.flatnonzero(allowed)
        if pool.size == 0:
            return here
        spots = [int(pool[int(np.argmin(np.linalg.norm(self.cand[pool] - p, axis=1)))])
                 for p in np.asarray(points).reshape(-1, 2)]
        rows_of = list(range(len(here))) if movable is None else movable
        cost = travel[np.ix_(rows_of, spots)]
        rows, cols = linear_sum_assignment(np.where(np.isfinite(cost), cost, 1e9))
        out = list(here)
        for r, c in zip(rows, cols, strict=True):
            out[rows_of[r]] = spots[c]
        return tuple(out)
