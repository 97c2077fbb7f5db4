"""The placement search: stations that serve a run of the patrol route, with little travel.

A run is a range of consecutive route samples (:mod:`.placement`). :meth:`PlacementSearch.find`
looks for a placement that serves it:

1. seeds: the placements passed in (e.g. the previous run's), the supports where they are
   (``origins``) and at their starts; k relays (k = 1..M) at the corners of, and evenly
   spaced along, the shortest path from the flows' static end to the run's farthest sample,
   the other supports where they are; the chain of the supports where they are *extended*
   towards that sample by the supports it can spare (:meth:`PlacementSearch._extensions`);
   combinations of named-location candidates when there are few. Every seed is *repaired*
   first (a station not clear of the run's route, or too close to another station, moves to
   the nearest candidate that is); the cheapest serving seed (by travel) wins;
2. if no seed serves the run, a compass *climb* from the best seeds on the lowest routing
   slack over the run's coarse samples: one station at a time moves to the candidate
   nearest to the point ``step`` metres away in one of 8 directions; the first move that
   lifts every coarse sample above the current lowest slack (+ ``CLIMB_GAIN``; tested with
   the cheap checks, hardest samples first) is taken; the step halves from ``CLIMB_STEP``
   to ``CANDIDATE_SPACING`` when none does.

:meth:`PlacementSearch.descend` then lowers the travel of a serving placement: per station,
the candidates cheaper for its robot (shortest-path metres from where it was) are bisected
for the cheapest that keeps the placement serving; robots are re-assigned (Hungarian), and
it repeats until no station moves.

Every evaluation is :class:`~.placement_eval.PlacementEval`'s (lazy feasibility with the
exact cheap checks first); a placement is accepted only after the check of all samples of
its run. The search uses no randomness.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from commsnav.core.arrays import BoolArray, FloatArray, IntArray
from commsnav.core.planner.goal import path_corners, point_at, relay_arcs, shortest_path
from commsnav.core.planner.placement import CANDIDATE_SPACING, Unserved
from commsnav.core.planner.placement_eval import Choice, PlacementEval, Ranges

CLIMB_STEP = 2.0  # m; the climb's first step
CLIMB_SEEDS = 2  # seeds climbed from
NAMED_SEEDS = 64  # combinations of named-location candidates tried at most
HARD = 8  # samples seeds are first scored on
DESCENT_GAIN = 0.05  # m; a descent move must save this much travel
CLIMB_GAIN = 1e-4  # a climb move must raise the lowest slack by this much
_ANGLES = np.arange(8) * (np.pi / 4)
DIRECTIONS = np.stack([np.cos(_ANGLES), np.sin(_ANGLES)], axis=1)


class PlacementSearch(PlacementEval):
    """Placement search over a fixed candidate set (see the module docstring)."""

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
            coarse[np.linspace(0, len(coarse) - 1, min(len(coarse), HARD)).astype(np.int64)],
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

        The SOCP at the 2 * HARD samples that were hardest before; if every other sample
        is at least as high as their lowest (cheap checks), the lowest is exact and the
        others keep their old values (only their order is used); else all are solved.
        """
        order = np.argsort(before, kind="stable")
        head, rest = order[:2 * HARD], order[2 * HARD:]
        out = before.copy()
        out[head] = self.slacks(self.cand[list(choice)], coarse[head])
        low = float(out[head].min())
        if len(rest) and not self.above(choice, coarse[rest], low):
            return self.slacks(self.cand[list(choice)], coarse)
        out[rest] = np.maximum(out[rest], low)
        return out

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
