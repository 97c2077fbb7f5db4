"""The independent re-verification of a plan (used by the planner tests and bench/plan_suite.py).

It shares nothing with :mod:`commsnav.core.planner.validity`: geometry with plain shapely
distances and containment, robot separation by dense sampling, and the routing with the
cvxpy statement of :mod:`commsnav.core.routing.oracle` (not the Clarabel hot path), at every
waypoint and every ``resolution`` metres of the fastest robot along every motion.
"""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import LineString, Point

from commsnav.core.mission.team import routing_spec
from commsnav.core.planner import Plan
from commsnav.core.routing.oracle import DppRoutingSolver, solve_cvxpy

TOL = 1e-6


class _Oracle:
    """The mission's geometry and routing, checked with code independent of the planner's."""

    def __init__(self, mission) -> None:
        self.mission, self.p = mission, mission.spec.planner
        self.free, self.boundary = mission.map.free, mission.map.free.boundary
        self.robots = mission.spec.robots
        self.mobile = [i for i, r in enumerate(self.robots) if not r.is_static]
        self.need = {i: self.robots[i].radius + self.p.clearance for i in self.mobile}
        self.rspec = routing_spec(mission)
        self.dpp = DppRoutingSolver(self.rspec)
        self.channel = mission.channel()

    def geometry(self, f, first=False):
        for i in self.mobile:
            pt = Point(f[i])
            r = self.robots[i].radius if first else self.need[i]
            assert self.free.contains(pt) and self.boundary.distance(pt) >= r - TOL, (i, f[i])
        for i in range(len(f)):
            for j in range(i + 1, len(f)):
                if i in self.mobile or j in self.mobile:
                    sep = max(self.p.safe_distance, self.robots[i].radius + self.robots[j].radius)
                    assert np.linalg.norm(f[i] - f[j]) >= sep - TOL, (i, j)

    def routing(self, f, solver=None):
        mean, var = self.channel.matrices(f)
        result = (solver or self.dpp.solve)(mean, var)
        assert result.slack >= self.p.margin - 1e-5, (result.slack, f)
        return result

    def move(self, a, b, first=False) -> int:
        """Assert the straight motion a -> b valid; return the formations routed."""
        move = np.linalg.norm(b - a, axis=1)
        for i in self.mobile:  # continuous sweep of every disc
            seg = LineString([a[i], b[i]]) if move[i] > 0 else Point(a[i])
            r = self.robots[i].radius if first else self.need[i]
            assert self.free.contains(seg) and self.boundary.distance(seg) >= r - TOL, (i, a, b)
        for t in np.linspace(0.0, 1.0, 41):  # separation along the motion, densely sampled
            self.geometry(a + t * (b - a), first=first)
        # routing every `resolution` metres of the fastest robot, from a, and at b
        frac = np.arange(1, int(np.floor(move.max() / self.p.resolution)) + 1) * self.p.resolution
        checked = 0
        for t in list(frac / max(move.max(), 1e-12)) + [1.0]:
            if t <= 1.0:
                self.routing(a + t * (b - a))
                checked += 1
        return checked


def oracle_moves(mission, forms) -> int:
    """Assert every straight move between consecutive formations (W, N, 2) valid.

    Geometry with shapely against the map, separation sampled densely, the routing (cvxpy)
    every ``resolution`` metres of the fastest robot; the first move needs the bare radius
    only. Returns the number of formations whose routing was checked.
    """
    oracle = _Oracle(mission)
    return sum(oracle.move(forms[w], forms[w + 1], first=w == 0) for w in range(len(forms) - 1))


def oracle_check(mission, plan: Plan) -> int:
    """Assert that a plan is valid; return the number of formations whose routing was checked.

    The start formation and the first move need only the bare radius (docs/plan-format.md).
    """
    oracle = _Oracle(mission)
    spec, p = mission.spec, mission.spec.planner
    forms, times, alpha = plan.formations_array(), plan.times_array(), plan.alpha_array()
    speeds = np.array([r.max_speed for r in spec.robots])
    # static robots never move; sensing robots end at their goals
    for i, r in enumerate(spec.robots):
        if r.is_static:
            assert np.allclose(forms[:, i], r.start)
    for g in spec.task.goals or []:
        i = mission.index(g.robot)
        assert np.linalg.norm(forms[-1, i] - np.array(mission.point(g.at))) <= g.tolerance + TOL
    # waypoints: valid, routing as recorded, steps and times as documented
    assert times[0] == 0.0 and np.all(np.diff(times) >= 0)
    checked = 0
    for w, f in enumerate(forms):
        oracle.geometry(f, first=w == 0)
        result = oracle.routing(f, lambda m, v: solve_cvxpy(oracle.rspec, m, v, p.margin))
        checked += 1
        assert abs(result.slack - plan.slack[w]) < 1e-4
        assert np.all(alpha[w] >= -1e-9) and np.all(alpha[w].sum(axis=(1, 2)) <= 1 + 1e-6)
    for w in range(len(forms) - 1):
        a, b = forms[w], forms[w + 1]
        move = np.linalg.norm(b - a, axis=1)
        assert move.max() <= p.waypoint_step + 1e-9
        assert times[w + 1] - times[w] == pytest.approx(np.max(move / speeds), abs=1e-9)
        checked += oracle.move(a, b, first=w == 0)
    return checked
