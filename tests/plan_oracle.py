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


def oracle_check(mission, plan: Plan) -> int:
    """Assert that a plan is valid; return the number of formations whose routing was checked.

    The start formation and the first move need only the bare radius (docs/plan-format.md).
    """
    spec, p = mission.spec, mission.spec.planner
    free, boundary = mission.map.free, mission.map.free.boundary
    robots = spec.robots
    mobile = [i for i, r in enumerate(robots) if not r.is_static]
    need = {i: robots[i].radius + p.clearance for i in mobile}
    forms, times, alpha = plan.formations_array(), plan.times_array(), plan.alpha_array()
    rspec = routing_spec(mission)
    dpp = DppRoutingSolver(rspec)
    channel = mission.channel()
    speeds = np.array([r.max_speed for r in robots])

    def geometry(f, first=False):
        for i in mobile:
            pt = Point(f[i])
            r = robots[i].radius if first else need[i]
            assert free.contains(pt) and boundary.distance(pt) >= r - TOL, (i, f[i])
        for i in range(len(f)):
            for j in range(i + 1, len(f)):
                if i in mobile or j in mobile:
                    sep = max(p.safe_distance, robots[i].radius + robots[j].radius)
                    assert np.linalg.norm(f[i] - f[j]) >= sep - TOL, (i, j)

    def routing(f, solver):
        mean, var = channel.matrices(f)
        result = solver(mean, var)
        assert result.slack >= p.margin - 1e-5, (result.slack, f)
        return result

    # static robots never move; sensing robots end at their goals
    for i, r in enumerate(robots):
        if r.is_static:
            assert np.allclose(forms[:, i], r.start)
    for g in spec.task.goals or []:
        i = mission.index(g.robot)
        assert np.linalg.norm(forms[-1, i] - np.array(mission.point(g.at))) <= g.tolerance + TOL
    # waypoints: valid, routing as recorded, steps and times as documented
    assert times[0] == 0.0 and np.all(np.diff(times) >= 0)
    checked = 0
    for w, f in enumerate(forms):
        geometry(f, first=w == 0)
        result = routing(f, lambda m, v: solve_cvxpy(rspec, m, v, p.margin))
        checked += 1
        assert abs(result.slack - plan.slack[w]) < 1e-4
        assert np.all(alpha[w] >= -1e-9) and np.all(alpha[w].sum(axis=(1, 2)) <= 1 + 1e-6)
    for w in range(len(forms) - 1):
        a, b = forms[w], forms[w + 1]
        move = np.linalg.norm(b - a, axis=1)
        assert move.max() <= p.waypoint_step + 1e-9
        assert times[w + 1] - times[w] == pytest.approx(np.max(move / speeds), abs=1e-9)
        for i in mobile:  # continuous sweep of every disc
            seg = LineString([a[i], b[i]]) if move[i] > 0 else Point(a[i])
            r = robots[i].radius if w == 0 else need[i]
            assert free.contains(seg) and boundary.distance(seg) >= r - TOL
        for t in np.linspace(0.0, 1.0, 41):  # separation along the motion, densely sampled
            geometry(a + t * (b - a), first=w == 0)
        # routing every `resolution` metres of the fastest robot, from a, and at b
        frac = np.arange(1, int(np.floor(move.max() / p.resolution)) + 1) * p.resolution
        for t in list(frac / max(move.max(), 1e-12)) + [1.0]:
            if t <= 1.0:
                routing(a + t * (b - a), dpp.solve)
                checked += 1
    return checked
