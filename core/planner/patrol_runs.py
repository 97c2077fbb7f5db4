"""Which stations serve which part of a patrol: one fixed placement, or runs along the route.

:func:`place_supports`:

1. **Fixed.** One placement for the whole lap (:meth:`PlacementSearch.find` with
   ``FIXED_SHARE`` of the placement budget).
2. **Runs.** Otherwise a *sweep* along the lap: the current placement serves the run as far
   as it can, checked breakpoint by breakpoint (one per metre and every route vertex; only
   the new samples each time); where it stops, a short climb (``REPAIR_MOVES`` moves) tries
   to serve the run up to the next breakpoint. When that fails the run ends at the last
   sample the placement serves, and the next run starts at that very sample with a
   placement found for the next ``LOOKAHEAD`` metres (or, failing that, the next sample),
   seeded with the previous one. The patrol robot waits at the sample where one run ends
   and the next begins while the supports move: at the last patrol location the run
   passed, if it passed one, else wherever it had to end, so a leg that no fixed placement
   serves is served in pieces.
3. **Approach.** The lap's first placement, if it serves the approach too (tried with a
   short climb when it does not at once); otherwise the approach gets a sweep of its own
   from the supports' starts, whose last run hands over to the lap's first stations at
   ``sequence[0]``.
4. **Travel.** Every run descended to less travel (from the stations before it, the
   starts for the first), within the placement budget.

So a patrol fails only where no placement is found for a sample and the one after it: the
error names that point (or a patrol location that no placement is found to serve at all).
The sweep is greedy (each run as long as the search can make it), not an optimum over the
number of runs.
"""

from __future__ import annotations

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.errors import PlanningError
from commsnav.core.planner.budget import Budget
from commsnav.core.planner.patrol_route import PatrolRoute
from commsnav.core.planner.placement import (
    Placement,
    PlacementResult,
    Unserved,
    candidate_stations,
)
from commsnav.core.planner.placement_eval import Choice, Ranges
from commsnav.core.planner.placement_search import PlacementSearch
from commsnav.core.planner.routes import Regions
from commsnav.core.planner.validity import Validity, infeasible_error

FIXED_SHARE = 0.25  # of the placement budget, for one placement of the whole lap
REPAIR_MOVES = 4  # climb moves that try to extend a run
LOOKAHEAD = 5.0  # m a new run's placement is first asked to serve
HANDOVER_BACK = 10.0  # m back along a run where the next placement may take over
Run = tuple[int, int, Choice]  # first sample, last sample, stations


def place_supports(validity: Validity, route: PatrolRoute, regions: Regions,
                   budget: Budget) -> PlacementResult:
    """Stations for the lap and the approach (module docstring).

    Raises:
        InfeasibleError: a point of the route that no placement is found to serve; the
            context names the patrol location (or the place on the route).
        PlanningError: the time limit ended before such a placement was found, or there
            is no room for stations.
    """
    mission = validity.mission
    support = tuple(i for i in mission.mobile if i != route.robot)
    if not support:
        return _no_support(validity, route)
    cand = candidate_stations(validity, route, support, regions)
    if not len(cand):
        raise PlanningError("patrol: no free space for the support robots' stations")
    search = PlacementSearch(validity, route, support, cand, budget)
    starts = mission.starts[list(support)]
    lap: Ranges = [(0, search.lap - 1)]
    approach: Ranges = [(search.lap, len(search.points) - 1)]
    search.budget = budget.share(FIXED_SHARE)
    fixed = search.find(lap, starts, [])
    search.budget = budget
    try:
        if isinstance(fixed, Unserved):
            runs = _sweep(search, lap[0], starts, fixed.choice)
        else:
            runs = [(0, search.lap - 1, fixed)]
        a, b, first = runs[0]
        pre: list[Run] = []
        idx, coarse, allowed = search.scope(approach)
        if not (search.fits(first, allowed) and search.serves(first, idx, coarse)):
            both = search.climb(first, [(a, b), approach[0]], moves=2 * REPAIR_MOVES)
            if isinstance(both, Unserved):
                pre = _sweep(search, approach[0], starts, None)
            else:
                runs[0] = (a, b, both)
    except _Unservable as exc:
        raise _unserved(validity, route, search, exc.unserved) from None
    return _result(search, route, support, pre, runs, starts)


def _sweep(search: PlacementSearch, span: tuple[int, int], origins: FloatArray,
           seed: Choice | None) -> list[Run]:
    """Runs covering the samples of ``span`` in order (module docstring, step 2)."""
    first, last = span
    bps = search.coarse(search.samples(first, last))
    runs: list[Run] = []
    a, here, choice, stuck = first, origins, seed, first + 1
    while True:
        choice, reached = _start_run(search, a, stuck, last, here, choice)
        if runs:  # where the patrol robot waits while the supports move
            pa, pb, previous = runs[-1]
            a = _handover(search, previous, choice, pa, pb)
            runs[-1] = (pa, a, previous)
        for b in bps[bps > reached]:
            piece = search.samples(reached + 1, int(b))
            _, _, allowed = search.scope([(a, int(b))])
            if search.fits(choice, allowed) and search.serves(choice, piece,
                                                              search.coarse(piece)):
                reached = int(b)
                continue
            got = search.climb(choice, [(a, int(b))], moves=REPAIR_MOVES)
            if not isinstance(got, Unserved):
                choice, reached = got, int(b)
                continue
            reached = _furthest(search, choice, a, reached, int(b))
            break
        runs.append((a, reached, choice))
        if reached >= last:
            return runs
        a, here, stuck = reached, search.cand[list(choice)], reached + 1


def _handover(search: PlacementSearch, previous: Choice, choice: Choice, first: int,
              last: int) -> int:
    """The sample where one run hands over to the next placement (``choice``).

    ``choice`` serves the route from ``last`` on; going back along the previous run (at
    most HANDOVER_BACK metres, breakpoint by breakpoint) while it serves that too, the
    breakpoint with the highest lower slack of the two placements is taken: the supports'
    move between them keeps the routing more easily there.
    """
    bps = search.coarse(search.samples(first + 1, last))
    bps = bps[search.arc[bps] >= search.arc[last] - HANDOVER_BACK][::-1]
    back = last
    for k in bps[bps < last]:
        piece = search.samples(int(k), back - 1)
        if not (search.fits(choice, search.scope([(int(k), last)])[2])
                and search.first_failure(choice, piece) is None):
            break
        back = int(k)
    shared = bps[bps >= back]
    if len(shared) < 2:
        return last
    worse = np.minimum(search.slacks(search.cand[list(previous)], shared),
                       search.slacks(search.cand[list(choice)], shared))
    return int(shared[int(np.argmax(worse))])


def _start_run(search: PlacementSearch, a: int, stuck: int, last: int, origins: FloatArray,
               previous: Choice | None) -> tuple[Choice, int]:
    """A placement for a run from sample a, past ``stuck`` (the previous run's end).

    Asked to serve up to LOOKAHEAD metres past ``stuck``, else up to ``stuck``, else the
    next sample only: first by a climb from the previous stations (a placement near them
    makes a short move between the runs), then by a search from every seed.

    Returns:
        The placement and the last sample it was found to serve.
    """
    seeds = [previous] if previous is not None else []
    stuck = min(stuck, last)
    arc = search.arc[stuck:last + 1]
    ahead = stuck + int(np.searchsorted(arc, arc[0] + LOOKAHEAD))
    got: Choice | Unserved | None = None
    for b in dict.fromkeys([min(ahead, last), stuck, min(a + 1, last)]):
        if previous is not None:
            got = search.climb(previous, [(a, b)])
            if not isinstance(got, Unserved):
                return got, b
        got = search.find([(a, b)], origins, seeds)
        if not isinstance(got, Unserved):
            return got, b
        if got.timed_out:
            break
    assert isinstance(got, Unserved)
    raise _Unservable(got)


class _Unservable(Exception):
    """No placement was found for the start of a run."""

    def __init__(self, unserved: Unserved) -> None:
        super().__init__("unserved")
        self.unserved = unserved


def _unserved(validity: Validity, route: PatrolRoute, search: PlacementSearch,
              got: Unserved) -> Exception:
    """The error for a point no placement was found to serve.

    A patrol location that no placement is found to serve on its own is named instead,
    if there is one (the leg's target first): it is what the user can change.
    """
    if got.timed_out:
        return PlanningError(f"patrol: no placement serving {_where(route, search, got.sample)}"
                             " found within the time limit; try a longer --time-limit")
    leg = int(route.sample_leg[got.sample]) if got.sample < search.lap else -1
    n = len(route.names)
    for j in [(leg + 1 + k) % n for k in range(n)]:
        k = int(np.flatnonzero(route.sample_leg == j)[0])  # leg j starts at location j
        alone = search.find([(k, k)], search.base[list(search.support)], [got.choice])
        if isinstance(alone, Unserved) and not alone.timed_out:
            got = alone
            break
    f = search.formations(search.cand[list(got.choice)], np.array([got.sample]))[0]
    return infeasible_error(validity, _where(route, search, got.sample), validity.route(f))


def _where(route: PatrolRoute, search: PlacementSearch, sample: int) -> str:
    point = search.points[sample]
    if sample < search.lap:
        return route.where(point)
    left = float(search.arc[-1] - search.arc[sample])
    return f"the approach to patrol location {route.names[0]} ({left:.1f} m before it)"


def _furthest(search: PlacementSearch, choice: Choice, a: int, reached: int, b: int) -> int:
    """The last sample in reached..b-1 up to which ``choice`` still serves the run from a."""
    k = reached
    while k + 1 < b and search.fits(choice, search.scope([(a, k + 1)])[2]):
        k += 1
    if k == reached:
        return reached
    fail = search.first_failure(choice, search.samples(reached + 1, k))
    return k if fail is None else fail - 1


def _result(search: PlacementSearch, route: PatrolRoute, support: tuple[int, ...],
            pre: list[Run], runs: list[Run], starts: FloatArray) -> PlacementResult:
    """Descend every run (in the order the robots drive them) and build the result.

    The lap's last run takes the first run's stations when they serve it (no move back at
    the end of the lap); the first run's descent then keeps serving both.
    """
    approach = (search.lap, len(search.points) - 1)
    extra: dict[int, Ranges] = {0: [] if pre else [approach]}  # more samples a run serves
    if len(runs) > 1:
        a, b, _ = runs[-1]
        idx, coarse, allowed = search.scope([(a, b)])
        if search.fits(runs[0][2], allowed) and search.serves(runs[0][2], idx, coarse):
            extra[0].append((a, b))
    wraps = len(extra[0]) > (0 if pre else 1)
    order = [(r, [(r[0], r[1])]) for r in pre] + [
        (r, [(r[0], r[1])] + extra.get(k, [])) for k, r in enumerate(runs)]
    origins, out = starts, []
    first_choice: Choice | None = None
    for n, ((a, b, choice), ranges) in enumerate(order):
        k = n - len(pre)
        if wraps and k == len(runs) - 1 and first_choice is not None:
            choice = first_choice  # the lap's first stations, already descended
        else:
            choice = search.descend(choice, ranges, origins)
        if k == 0:
            first_choice = choice
        stations = search.cand[list(choice)]
        idx = search.samples(a, b)
        slack = search.lowest(choice, idx)
        legs = _legs(route, idx[idx < search.lap])
        out.append(Placement(stations, a, b, legs, slack, search.cost(
            choice, search.travel(origins))))
        origins = stations
    return PlacementResult(support, tuple(out[len(pre):]), tuple(out[:len(pre)]),
                           len(search.cand), search.evaluations, len(search.points))


def _legs(route: PatrolRoute, idx: np.ndarray) -> tuple[int, ...]:
    """The legs a run of lap samples drives on (not a leg it only touches at a location)."""
    if len(idx) == 0:
        return ()
    leg = route.sample_leg
    ks = list(idx[1:]) if len(idx) > 1 else list(idx)
    if len(ks) > 1 and ks[-1] > 0 and leg[ks[-1]] != leg[ks[-1] - 1]:
        ks = ks[:-1]  # ends where a leg begins
    return tuple(sorted({int(leg[k]) for k in ks}))


def _no_support(validity: Validity, route: PatrolRoute) -> PlacementResult:
    points = np.concatenate([route.samples, route.approach_samples])
    base = np.repeat(validity.mission.starts[None], len(points), axis=0)
    base[:, route.robot] = points
    for k, f in enumerate(base):
        result = validity.route(f)
        if not result.feasible:
            raise infeasible_error(validity, route.where(points[k]), result)
    lap = Placement(np.zeros((0, 2)), 0, len(route.samples) - 1, tuple(range(len(route.legs))),
                    0.0, 0.0)
    return PlacementResult((), (lap,), (), 0, 0, len(points))
