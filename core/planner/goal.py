"""The goal region: formations with every sensing robot at its goal and the routing feasible.

Sensing robots must end within their goal's tolerance; where the support robots end is the
planner's choice. The search (random sampling cost 2.6-3.3 s in the prototype, field notes 8):

1. a tree joining the flows' fixed ends (goals, static robots) in free space eroded by the
   relay radius (:func:`flow_tree`, a greedy Steiner tree): shortest paths on the eroded
   polygon's grid roadmap pulled taut (:mod:`.roadmap`; good relay placements hug the
   inner corners, which is where those paths bend), a path that joins the tree cut where
   it meets it, so relays shared by several flows (goals in different branches) are
   placed once;
2. seeds: relays at the corners of the tree's branches (the rest splitting the longest
   hops), and relays evenly spaced along them, in proportion to the branches' lengths;
   support robots are assigned to slots by the smallest total squared distance from their
   starts;
3. a compass search over the relays' arc-length positions on the branches, maximising the
   routing slack s, then a small 2-D polish of the relays (sensing robots stay at their
   goals, where the controller's waypoint tolerance is all the error left);
4. the fewest relays that reach the margin, plus ``RELAY_SPARE``, are used (found with
   the same search, stopping at the first feasible formation); the other support robots
   stay where they start, so the RRT moves only the robots that have to move.

Every evaluated robot position is snapped into the robot's region (:mod:`.routes`), so it
is in free space and reachable by construction; the validity checker still checks it. The
result is a handful of valid goal formations, best first, that OMPL's ``GoalStates`` can
sample (RRTConnect and RRT* both use it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.optimize import linear_sum_assignment
from shapely.geometry.base import BaseGeometry

from commsnav.core.arrays import FloatArray
from commsnav.core.errors import PlanningError
from commsnav.core.planner.budget import Budget
from commsnav.core.planner.roadmap import Roadmap, build_roadmap, polygon_parts
from commsnav.core.planner.routes import Regions
from commsnav.core.planner.validity import Validity, infeasible_error

_MIN_STEP = 0.1  # m; the compass search stops below this step
_CORNER_MERGE = 0.6  # m; path vertices closer than this are one corner
RELAY_SPARE = 1  # relays placed beyond the fewest that reach the margin
TREE_JOIN = 1.0  # m; a new branch of the flow tree starts where its path leaves the tree


@dataclass(frozen=True)
class GoalSearch:
    """Outcome of the goal formation search.

    Attributes:
        formations: (G, N, 2) valid goal formations, best slack first.
        slack: routing slack s of the best one.
        evaluations: formations evaluated.
        paths: shortest paths (P, 2) of the flows, for plots and reports.
        movers: robots that move from their start (goal robots and the relays used).
    """

    formations: FloatArray
    slack: float
    evaluations: int
    paths: tuple[FloatArray, ...]
    movers: tuple[int, ...]


def shortest_path(region: BaseGeometry, a: FloatArray, b: FloatArray) -> FloatArray:
    """A shortest path from a to b inside ``region``, on its grid roadmap (:mod:`.roadmap`).

    Cost: O(C + N log N) for the roadmap's C grid cells and N nodes; a caller with several
    paths in one region builds the roadmap once (:func:`flow_tree` does).

    Returns:
        (P, 2) vertices from a to b; the straight segment if no path joins them.
    """
    return roadmap_of(region, a).path(a, b)


def roadmap_of(region: BaseGeometry, point: FloatArray) -> Roadmap:
    """The roadmap of the part of ``region`` holding ``point`` (or nearest to it)."""
    parts = polygon_parts(region)
    if not parts:
        raise PlanningError("no free space is left for the support robots' radius")
    dist = shapely.distance(np.array(parts, dtype=object), shapely.points(point))
    return build_roadmap(parts[int(np.argmin(dist))])


def path_corners(path: FloatArray) -> FloatArray:
    """Arc-length positions of the path's corners (clusters of bends merged)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    inner = arc[1:-1]
    out: list[list[float]] = []
    for u in inner:
        if out and u - out[-1][-1] < _CORNER_MERGE:
            out[-1].append(float(u))
        else:
            out.append([float(u)])
    return np.array([c[len(c) // 2] for c in out], dtype=np.float64)


def point_at(path: FloatArray, u: FloatArray) -> FloatArray:
    """Points of a polyline at arc lengths u."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    return np.stack([np.interp(u, arc, path[:, 0]), np.interp(u, arc, path[:, 1])], axis=-1)


def relay_arcs(length: float, corners: FloatArray, m: int) -> list[FloatArray]:
    """Relay arc positions: at corners (longest hops split), and evenly spaced."""
    even = np.arange(1, m + 1) * length / (m + 1)
    if m == 0:
        return [even]
    at = list(corners[(corners > 0) & (corners < length)])
    if len(at) > m:
        at = list(np.asarray(at)[np.linspace(0, len(at) - 1, m).round().astype(int)])
    while len(at) < m:
        knots = np.sort(np.concatenate([[0.0, length], np.asarray(at)]))
        gap = int(np.argmax(np.diff(knots)))
        at.append(0.5 * (knots[gap] + knots[gap + 1]))
    return [np.sort(np.asarray(at)), even]


def find_goal_formations(validity: Validity, regions: Regions, budget: Budget, count: int = 3,
                         on_eval: Callable[[], None] | None = None) -> GoalSearch:
    """Search valid goal formations (see the module docstring).

    The fewest relays that reach the margin, plus ``RELAY_SPARE``, are placed; the other
    support robots stay where they start (fewer robots to move makes the RRT's job easier).

    Args:
        validity: the mission's validity checker.
        regions: the mobile robots' regions (every candidate is snapped into them).
        budget: the search stops with what it has at its deadline (stage ``goal``).
        count: how many goal formations to return at most.
        on_eval: called after every evaluation (progress reporting).

    Raises:
        InfeasibleError: no goal formation reaches the planning margin; names the flow,
            robot and shortfall of the best formation found, and that best slack.
    """
    mission = validity.mission
    goals = {mission.index(g.robot): (np.array(mission.point(g.at)), g.tolerance)
             for g in (mission.spec.task.goals or [])}
    base = mission.starts.copy()
    for i, (p, _) in goals.items():
        base[i] = regions.snap(i, p)
    support = [i for i in mission.mobile if i not in goals]
    radius = float(np.max(validity.radius, initial=0.0))
    paths = flow_tree(validity, base, mission.map.eroded(radius + 0.02), support)
    evals = [0]
    snapped: dict[tuple[int, int, float], FloatArray] = {}

    def place(u: FloatArray, owner: list[int], slots: list[int]) -> FloatArray:
        f = np.array(base, dtype=np.float64)
        for robot, slot, uu in zip(owner, slots, u, strict=True):
            key = (robot, slot, round(float(uu), 9))
            if key not in snapped:
                snapped[key] = regions.snap(robot, point_at(paths[slot], uu))
            f[robot] = snapped[key]
        return f

    def evaluate(f: FloatArray) -> float:
        evals[0] += 1
        if on_eval is not None:
            on_eval()
        return float(validity.slack(f))  # s of eq. 5 at the sources, -inf if it collides

    def search(m: int, enough: float) -> list[tuple[float, FloatArray, list[int]]]:
        slots = _allocate(paths, m)
        lengths = np.array([_length(paths[k]) for k in slots])
        out = []
        for seed in _slot_seeds(paths, slots):
            owner = _assign(mission.starts, support, [point_at(paths[k], u)
                                                      for k, u in zip(slots, seed, strict=True)])

            def objective(uu: FloatArray, o: list[int] = owner) -> float:
                return evaluate(place(uu, o, slots))

            u, slack = _compass(objective, seed, lengths, budget, enough)
            out.append((slack, place(u, owner, slots), owner))
            if slack >= enough or budget.expired("goal"):
                break
        return sorted(out, key=lambda t: -t[0])

    use = len(support)
    for m in range(len(support)):  # the fewest relays that reach the margin
        if search(m, validity.margin)[0][0] >= validity.margin:
            use = min(m + RELAY_SPARE, len(support))
            break
        if budget.expired("goal"):
            break
    tried = search(use, np.inf)
    best_slack, best, owner = tried[0]
    movers = sorted([*goals, *owner])
    # goal robots stay where they were snapped (at the goal, unless a wall is closer): the
    # controller stops within delta of the last waypoint, and any offset adds to that
    keep = {i: (p, float(np.linalg.norm(best[i] - p)) + 1e-9) for i, (p, _) in goals.items()}
    best, best_slack = _polish(evaluate, regions, best, best_slack, keep, movers, budget)
    if best_slack < validity.margin:
        late = ", search cut short by the time limit" if "goal" in budget.hits else ""
        err = infeasible_error(validity, "goal formation", validity.route(best))
        err.args = (f"{err} (best routing slack {best_slack:.3f} over {evals[0]} placements "
                    f"of {len(owner)} relays{late}; margin {validity.margin})",)
        raise err
    found = [best] + [f for s, f, o in tried[1:] if s >= validity.margin and o == owner]
    found = [f for f in found if validity.formation_ok(f)][:count]
    if not found:
        raise PlanningError("goal formation search: no candidate passed the validity check")
    return GoalSearch(np.stack(found), best_slack, evals[0], tuple(paths), tuple(movers))


def _move(regions: Regions, formation: FloatArray, robot: int, delta: FloatArray
          ) -> FloatArray:
    """A copy of ``formation`` with ``robot`` moved by ``delta`` (kept in its region)."""
    out = np.array(formation, dtype=np.float64)
    out[robot] = regions.snap(robot, out[robot] + delta)
    return out


def _length(path: FloatArray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def flow_tree(validity: Validity, base: FloatArray, region: BaseGeometry,
              support: list[int]) -> list[FloatArray]:
    """Branches of a tree joining the fixed ends of the flows (goals, static robots).

    A greedy Steiner tree over shortest paths: from the first flow's fixed end, the terminal
    nearest to the tree joins it along its shortest path, cut where the path comes within
    ``TREE_JOIN`` of the tree; every branch is one relay path, so relays that serve several
    flows are placed once.
    """
    fixed_ends = set(range(len(base))) - set(support)
    terms: list[int] = []
    for f in validity.solver.spec.flows:
        if f.source in fixed_ends and f.destination in fixed_ends:
            terms.extend(t for t in (f.destination, f.source) if t not in terms)
    if not terms:  # every flow has a free end: relays between a static robot and the goals
        static = [i for i in range(len(base)) if i not in validity.mission.mobile]
        return [shortest_path(region, base[static[0]], base[validity.mission.mobile[0]])]
    roadmap = roadmap_of(region, base[terms[0]])
    joined = [terms[0]]
    branches: list[FloatArray] = []
    todo = [t for t in terms[1:] if np.linalg.norm(base[t] - base[terms[0]]) > 1e-9]
    from_joined: dict[int, dict[int, FloatArray]] = {}
    while todo:
        for u in joined:  # one Dijkstra per joined terminal, all targets at once
            if u not in from_joined:
                got = roadmap.paths_from(base[u], [base[t] for t in terms])
                from_joined[u] = dict(zip(terms, got, strict=True))
        pairs = [(t, from_joined[u][t]) for t in todo for u in joined]
        t, path = min(pairs, key=lambda tp: _length(tp[1]))
        branches.append(_cut(path, branches))
        joined.append(t)
        todo.remove(t)
    return branches


def _cut(path: FloatArray, tree: list[FloatArray]) -> FloatArray:
    """The part of ``path`` (from the tree to a terminal) beyond its last point near the tree."""
    if not tree:
        return path
    lines = shapely.union_all([shapely.LineString(b) if len(b) > 1 else shapely.Point(b[0])
                               for b in tree])
    length = _length(path)
    u = np.linspace(0.0, length, max(2, int(np.ceil(length / 0.2)) + 1))
    near = shapely.distance(lines, shapely.points(point_at(path, u))) < TREE_JOIN
    if not near.any():
        return path
    cut = float(u[int(np.flatnonzero(near)[-1])])
    if cut >= length - 1e-9:
        return path[-1:].repeat(2, axis=0)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    rest = path[arc > cut]
    return np.vstack([point_at(path, np.array([cut])), rest])


def _allocate(paths: list[FloatArray], m: int) -> list[int]:
    """Which path each of m relay slots is on, in proportion to the paths' lengths."""
    lengths = np.array([_length(p) for p in paths])
    share = lengths / max(lengths.sum(), 1e-9) * m
    counts = np.floor(share).astype(int)
    for k in np.argsort(-(share - counts), kind="stable")[: m - counts.sum()]:
        counts[k] += 1
    return [k for k, c in enumerate(counts) for _ in range(c)]


def _slot_seeds(paths: list[FloatArray], slots: list[int]) -> list[FloatArray]:
    per_path = []
    for k, path in enumerate(paths):
        m = slots.count(k)
        per_path.append(relay_arcs(_length(path), path_corners(path), m))
    n_seeds = max(len(s) for s in per_path)
    return [np.concatenate([s[min(i, len(s) - 1)] for s in per_path]) for i in range(n_seeds)]


def _assign(starts: FloatArray, support: list[int], points: list[FloatArray]) -> list[int]:
    """Support robot for every slot: least total squared distance from the starts."""
    if not support:
        return []
    cost = np.array([[float(np.sum((starts[r] - p) ** 2)) for p in points] for r in support])
    rows, cols = linear_sum_assignment(cost)
    owner = [0] * len(points)
    for r, c in zip(rows, cols, strict=True):
        owner[c] = support[r]
    return owner


def _compass(f: Callable[[FloatArray], float], x0: FloatArray, upper: FloatArray,
             budget: Budget, enough: float) -> tuple[FloatArray, float]:
    """Maximise f by a compass search on [0, upper], steps halving down to _MIN_STEP.

    Stops early once f reaches ``enough``.
    """
    x, fx = x0.astype(np.float64).copy(), f(x0)
    step = float(np.max(upper, initial=1.0)) / max(4 * (len(x0) + 1), 1)
    while step >= _MIN_STEP and len(x) and fx < enough and not budget.expired("goal"):
        improved = False
        for j in range(len(x)):
            for sign in (1.0, -1.0):
                y = x.copy()
                y[j] = np.clip(y[j] + sign * step, 0.0, upper[j])
                fy = f(y)
                if fy > fx + 1e-9:
                    x, fx, improved = y, fy, True
                    break
        if not improved:
            step /= 2.0
    return x, fx


def _polish(evaluate: Callable[[FloatArray], float], regions: Regions, f0: FloatArray,
            s0: float, goals: dict[int, tuple[FloatArray, float]], movers: list[int],
            budget: Budget) -> tuple[FloatArray, float]:
    """Small 2-D compass moves of the moving robots (kept in their regions).

    A goal robot stays within ``goals[i][1]`` of its goal ``goals[i][0]``.
    """
    best, best_s = f0, s0
    step = 0.4
    while step >= _MIN_STEP and not budget.expired("goal"):
        improved = False
        for i in movers:
            for d in ((step, 0.0), (-step, 0.0), (0.0, step), (0.0, -step)):
                cand = _move(regions, best, i, np.array(d))
                if i in goals and np.linalg.norm(cand[i] - goals[i][0]) > goals[i][1]:
                    continue
                s = evaluate(cand)
                if s > best_s + 1e-9:
                    best, best_s, improved = cand, s, True
        if not improved:
            step /= 2.0
    return best, best_s
