"""OMPL over the team's chart: the joint state space, planning (RRTConnect, RRT*), shortcuts.

The state space is a box of chart coordinates (:class:`TeamChart`, one chart per robot),
so every sample the default (C++) sampler draws is a formation in free space. OMPL's distance
and interpolation act on chart coordinates; a motion between two states is the straight
world segment between their formations, and the motion validator checks exactly that segment
(:meth:`Validity.motion_ok`). The path returned is therefore valid as a polyline of world
formations, whatever OMPL would interpolate in between.

OMPL objects never leave :func:`plan_states`: keeping them alive at interpreter exit makes
nanobind report leaks (field notes section 3). The OMPL random generator is seeded from the
caller's numpy generator, and OMPL's log is kept at WARN so nothing reaches stdout.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.errors import PlanningError
from commsnav.core.planner.budget import Budget
from commsnav.core.planner.chart import (
    BoxChart,
    Chart,
)
from commsnav.core.planner.validity import Validity, motion_fractions

Tick = Callable[[], None]

RRTSTAR_EXTRA_ITERATIONS = 100  # RRT* keeps improving this many iterations after a solution
RRTSTAR_GOAL_BIAS = 0.2  # RRT* steers towards a goal state this often (OMPL default 0.05)
SHORTCUT_SPACING = 1.0  # m; vertices inserted along segments before shortcutting


@dataclass(frozen=True, eq=False)
class TeamChart:
    """The joint chart of the mobile robots; static robots stay at ``fixed``.

    A state is the chart coordinates of the mobile robots in index order, two each.

    Attributes:
        charts: one chart per mobile robot.
        mobile: indices of the mobile robots.
        fixed: (N, 2) formation supplying the static robots' positions.
    """

    charts: tuple[Chart | BoxChart, ...]
    mobile: tuple[int, ...]
    fixed: FloatArray

    @property
    def low(self) -> FloatArray:
        """Lower bounds of the state box (2M,)."""
        return np.array([b for c in self.charts for b in c.box[0]], dtype=np.float64)

    @property
    def high(self) -> FloatArray:
        """Upper bounds of the state box (2M,)."""
        return np.array([b for c in self.charts for b in c.box[1]], dtype=np.float64)

    def formations(self, states: FloatArray) -> FloatArray:
        """Formations (B, N, 2) of states (B, 2M)."""
        st = np.asarray(states, dtype=np.float64).reshape(-1, len(self.charts), 2)
        out = np.repeat(self.fixed[None], len(st), axis=0)
        for j, (i, c) in enumerate(zip(self.mobile, self.charts, strict=True)):
            out[:, i] = c.to_world(st[:, j])
        return out

    def subset(self, robots: tuple[int, ...]) -> TeamChart:
        """The team chart of some mobile robots; the others stay at ``fixed``."""
        return TeamChart(tuple(self.chart_of(i) for i in robots), robots, self.fixed)

    def state_of(self, formation: FloatArray) -> FloatArray:
        """The state whose formation is nearest to ``formation`` (see Chart.from_world)."""
        f = np.asarray(formation, dtype=np.float64)
        return np.concatenate([c.from_world(f[i])[0] for i, c in
                               zip(self.mobile, self.charts, strict=True)])

    def chart_of(self, robot: int) -> Chart | BoxChart:
        """The chart of a mobile robot (by robot index)."""
        return self.charts[self.mobile.index(robot)]


def quiet_ompl() -> None:
    """Keep OMPL's log at WARN (its default DEBUG output goes to stdout)."""
    import ompl.util as ou

    ou.setLogLevel(ou.LogLevel.LOG_WARN)


def seed_ompl(seed: int) -> None:
    """Seed OMPL's generator; silence the 'already started' error it logs when re-seeded."""
    import ompl.util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(int(seed))
    ou.setLogLevel(ou.LogLevel.LOG_WARN)


def plan_states(team: TeamChart, validity: Validity, start: FloatArray, goals: FloatArray,
                algorithm: str, seed: int, budget: Budget, step: float,
                tick: Callable[[], None] | None = None) -> FloatArray:
    """Plan from a start state to one of the goal states with OMPL.

    Args:
        team: the team chart (state space and the map to formations).
        validity: the validity checker.
        start: (2M,) start state.
        goals: (G, 2M) goal states.
        algorithm: ``rrtconnect`` or ``rrtstar``.
        seed: OMPL seed.
        budget: planning gives up at its deadline (stage ``rrt``).
        step: the planner's range (longest extension), in chart units.
        tick: called from the checkers (progress reporting).

    Returns:
        (P, 2M) states of the path, start first.

    Raises:
        SearchExhausted: no exact solution before the deadline (with the states searched).
        KeyboardInterrupt: Ctrl-C, re-raised once OMPL has stopped (within one callback).
    """
    errors: list[BaseException] = []
    states, stats, tree = _solve(team, validity, start, goals, algorithm, seed, budget, step,
                                 tick, errors)
    if errors:  # raised here, once every OMPL object is gone (nanobind leaks otherwise)
        raise errors[0]
    if states is None:
        raise SearchExhausted(
            f"no plan found within the time limit ({stats[0]} motions checked, {stats[1]} "
            "routing checks); try a longer --time-limit", tree)
    return states


class SearchExhausted(PlanningError):
    """The RRT stopped at its deadline without a solution.

    Attributes:
        tree: (V, 2M) the states of the search trees (valid formations reached).
    """

    def __init__(self, message: str, tree: FloatArray) -> None:
        super().__init__(message)
        self.tree = tree


def _guard(fn: Callable[..., bool], errors: list[BaseException], failed: bool = False
           ) -> Callable[..., bool]:
    """Wrap a callback: an exception is kept (without the frames holding OMPL objects).

    Once an exception is kept the callback answers ``failed`` without running: False for a
    validity check (reject), True for the termination condition (stop now).
    """

    def wrapped(*args: Any) -> bool:
        if errors:
            return failed
        try:
            return fn(*args)
        except BaseException as exc:  # noqa: BLE001 - re-raised by plan_states
            exc.add_note("".join(traceback.format_exception(exc)))
            errors.append(exc.with_traceback(None))
            return failed

    return wrapped


def _solve(team: TeamChart, validity: Validity, start: FloatArray, goals: FloatArray,
           algorithm: str, seed: int, budget: Budget, step: float,
           tick: Callable[[], None] | None, errors: list[BaseException]
           ) -> tuple[FloatArray | None, tuple[int, int], FloatArray]:
    import ompl.base as ob
    import ompl.geometric as og

    quiet_ompl()
    seed_ompl(seed)
    dim = len(team.low)
    space = ob.RealVectorStateSpace(dim)
    bounds = ob.RealVectorBounds(dim)
    for i, (lo, hi) in enumerate(zip(team.low, team.high, strict=True)):
        bounds.setLow(i, float(lo))
        bounds.setHigh(i, float(hi))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)

    def vec(state: Any) -> FloatArray:
        return np.array([state[i] for i in range(dim)], dtype=np.float64)

    def valid(state: Any) -> bool:  # x(t) in F and eq. 6 feasible
        if tick is not None:
            tick()
        return bool(validity.formation_ok(team.formations(vec(state)[None])[0]))

    def motion(s1: Any, s2: Any) -> bool:
        if tick is not None:
            tick()
        f = team.formations(np.stack([vec(s1), vec(s2)]))
        return bool(validity.motion_ok(f[0], f[1]))

    si.setStateValidityChecker(_guard(valid, errors))
    validator = _motion_validator(ob, si, _guard(motion, errors))
    si.setMotionValidator(validator)
    si.setup()
    pdef = ob.ProblemDefinition(si)
    pdef.addStartState(_state(space, start))
    goal = ob.GoalStates(si)
    for g in goals:
        goal.addState(_state(space, g))
    goal.setThreshold(1e-9)
    pdef.setGoal(goal)
    planner = og.RRTstar(si) if algorithm == "rrtstar" else og.RRTConnect(si)
    if algorithm == "rrtstar":
        planner.setGoalBias(RRTSTAR_GOAL_BIAS)
    planner.setRange(float(step))
    planner.setProblemDefinition(pdef)
    planner.setup()
    first = [-1]  # RRT* iteration at which a first solution existed

    def stop() -> bool:
        if errors or budget.expired("rrt"):
            return True
        if algorithm != "rrtstar" or not np.isfinite(planner.bestCost().value()):
            return False
        first[0] = planner.numIterations() if first[0] < 0 else first[0]
        return bool(planner.numIterations() - first[0] >= RRTSTAR_EXTRA_ITERATIONS)

    planner.solve(ob.PlannerTerminationCondition(_guard(stop, errors, failed=True)))
    counts = (validity.stats.motions, validity.solver.stats.checks)
    if errors:
        return None, counts, np.zeros((0, dim))
    if not pdef.hasExactSolution():
        data = ob.PlannerData(si)
        planner.getPlannerData(data)
        tree = [vec(data.getVertex(k).getState()) for k in range(data.numVertices())]
        return None, counts, np.stack(tree) if tree else np.zeros((0, dim))
    path = pdef.getSolutionPath()
    return np.stack([vec(path.getState(k)) for k in range(path.getStateCount())]), counts, \
        np.zeros((0, dim))


def _motion_validator(ob: Any, si: Any, fn: Callable[[Any, Any], bool]) -> Any:
    class _Validator(ob.MotionValidator):  # type: ignore[misc]
        # si is passed in, never captured: a reference from the class to si would close a
        # cycle through C++ (si owns the validator) that nanobind reports as leaked
        def __init__(self, info: Any, check: Callable[[Any, Any], bool]) -> None:
            super().__init__(info)
            self._check = check

        def checkMotion(self, s1: Any, s2: Any) -> bool:  # noqa: N802 - OMPL's name
            return bool(self._check(s1, s2))

    return _Validator(si, fn)


def _state(space: Any, values: FloatArray) -> Any:
    s = space.allocState()
    for i, v in enumerate(values):
        s[i] = float(v)
    return s


def densify(path: FloatArray, resolution: float, spacing: float = SHORTCUT_SPACING
            ) -> FloatArray:
    """Insert checked formations along each segment, about ``spacing`` metres apart.

    The inserted formations are among those the motion check evaluated (its fractions), so
    they are valid whenever the segment is.
    """
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        frac = motion_fractions(a, b, resolution)
        every = max(1, int(round(spacing / resolution)))
        keep = frac[every - 1 :: every]
        if keep.size == 0 or keep[-1] != 1.0:
            keep = np.append(keep, 1.0)
        out.append(a + keep[:, None, None] * (b - a))
    return np.concatenate(out)


def shortcut(path: FloatArray, validity: Validity, rng: np.random.Generator,
             attempts: int, extra: Budget | None = None,
             tick: Callable[[], None] | None = None) -> FloatArray:
    """Shorten a valid path of formations (P, N, 2); every segment it keeps is valid.

    Random shortcuts i -> j replace the formations between them when the straight motion is
    valid, which never lengthens any robot's path. ``attempts`` tries always run (so the
    result depends only on the seed); with an ``extra`` budget more tries follow until it is
    spent (stage ``shortcut``) or 2 * P tries in a row fail.
    """
    pts = list(densify(path, validity.resolution))
    done, failed = 0, 0
    while len(pts) > 2:
        if done >= attempts and (extra is None or failed > 2 * len(pts)
                                 or extra.expired("shortcut")):
            break
        done += 1
        i, j = sorted(int(x) for x in rng.choice(len(pts), size=2, replace=False))
        if j - i < 2:
            continue
        if tick is not None:
            tick()
        if validity.motion_ok(pts[i], pts[j]):
            pts = pts[: i + 1] + pts[j:]
            failed = 0
        else:
            failed += 1
    return np.stack(pts)
