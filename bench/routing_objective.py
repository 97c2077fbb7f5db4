"""The hybrid's routing objective at the levine-corner plan's formations, before vs after.

For every waypoint formation of ``commsnav plan levine-corner --seed 0`` with the mission's own
channel, the sensing robot's (source's) margin of:

* ``LP``: the expected-value SOCP (robust routing with no variance term): the most the mean
  rates can carry;
* ``robust``: the robust SOCP (eq. 4-6, the planner's): its guaranteed margin a_min + s, and
  the mean margin of its routing;
* ``before``: the distributed routing with the old objective (log utility at every node,
  relays included, ``c = 0.5``), converged (``--rounds`` rounds from a cold start);
* ``after``: the same with the new objective (U at the source only, relays >= 0,
  ``c = 0.01``), and the rounds it needs to settle within 0.01 of the central optimum of its
  problem (10) (cvxpy, core/routing/utility_oracle.py);
* ``robust beta``: the least value of the robust communication obstacle (eq. 7 with
  ``a - z sd``, z the plan's, tolerance e) over the robots for the converged ``after`` routing,
  at the waypoint itself: below 0 the robust obstacle would hold a robot short of the
  planner's own waypoint (the reason ``controller.obstacle_margin`` defaults to ``mean``);
* warm re-settling: from the routing converged at waypoint w, the rounds until the margins at
  waypoint w + 1 stay within 0.01 of that formation's optimum, before and after (a team at top
  speed moves one waypoint step in 20 rounds at 10 Hz).

Run:  .venv/bin/python bench/routing_objective.py [--rounds 800] [--every 1]
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

import numpy as np

from commsnav.core.control.dual_routing import (
    DualParams,
    local_flows,
    network_margins,
    run_static,
)
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.team import routing_spec
from commsnav.core.planner.pipeline import plan_mission
from commsnav.core.routing import Flow, RoutingSolver, RoutingSpec
from commsnav.core.routing.utility_oracle import solve_utility_problem

TOL = 0.01
BEFORE = DualParams(c=0.5, relay_w=1.0)  # the objective before issue 11
AFTER = DualParams()


def settle(err: np.ndarray) -> int | None:
    """First round from which ``err`` stays within TOL (None: not within the horizon)."""
    bad = np.flatnonzero(err > TOL)
    if bad.size and bad[-1] >= err.size - 5:
        return None
    return int(bad[-1] + 1) if bad.size else 0


def robust_beta(alpha: np.ndarray, mean: np.ndarray, var: np.ndarray, dest: int, src: int,
                a_min: float, z: float, e: float) -> float:
    """Least robust eq. 7 value over the robots other than the destination (one flow)."""
    a = (alpha * mean).sum(1) - (alpha * mean).sum(0)
    sd = np.sqrt((alpha**2 * var).sum(1) + (alpha**2 * var).sum(0))
    need = np.where(np.arange(mean.shape[0]) == src, a_min, 0.0)
    value = a - z * sd - need + e
    return float(np.delete(value, dest).min())


def warm_settles(formations: np.ndarray, channel: Any, flows: Sequence[Flow], p: DualParams,
                 horizon: int) -> np.ndarray:
    """Rounds to re-settle at each waypoint from the routing converged at the one before."""
    n = formations.shape[1]
    fl = [local_flows(flows, i) for i in range(n)]
    states = run_static(channel.matrices(formations[0])[0], fl, p, horizon).states
    out = []
    for pos in formations[1:]:
        mean, _ = channel.matrices(pos)
        opt = solve_utility_problem(mean, flows, c=p.c, w=p.w, relay_w=p.relay_w, e_u=p.e_u,
                                    link_min=p.link_min)
        run = run_static(mean, fl, p, horizon, states=states)
        err = np.abs(run.margin - opt.margin[None]).reshape(horizon, -1).max(1)
        bad = np.flatnonzero(err > TOL)
        out.append(int(bad[-1] + 1) if bad.size else 0)
        states = run.states
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=800)
    ap.add_argument("--every", type=int, default=1, help="use every n-th waypoint")
    args = ap.parse_args()
    mission = load_mission("levine-corner")
    spec = routing_spec(mission)
    flows = spec.flows
    src, amin = flows[0].source, flows[0].a_min
    plan = plan_mission(mission, seed=0)
    channel = mission.channel()
    robust = RoutingSolver(spec)
    lp = RoutingSolver(RoutingSpec(spec.n, flows, confidence=spec.confidence))
    fl = [local_flows(flows, i) for i in range(spec.n)]
    dest = np.array([f.destination for f in flows])
    print(f"levine-corner, plan seed 0, {plan.formations_array().shape[0]} waypoints; source "
          f"margin (a_min {amin}); distributed after {args.rounds} rounds from a cold start")
    print(f"{'wp':>3} {'LP':>6} {'robust':>7} {'(mean)':>7} {'before':>7} {'after':>7} "
          f"{'opt(10)':>8} {'settle':>7} {'relay min':>9} {'robust beta':>12}")
    rows = []
    for w, pos in enumerate(plan.formations_array()):
        if w % args.every:
            continue
        mean, var = channel.matrices(pos)
        res_lp = lp.solve(mean, np.zeros_like(mean))
        res_rb = robust.solve(mean, var)
        a_lp = amin + res_lp.slack
        a_rb = amin + res_rb.slack
        rb_mean = (network_margins(res_rb.alpha, mean, dest)[src, 0]
                   if res_rb.alpha is not None else float("nan"))
        out = []
        for p in (BEFORE, AFTER):
            run = run_static(mean, fl, p, args.rounds)
            out.append(network_margins(run.alpha[-1], mean, dest))
        opt = solve_utility_problem(mean, flows, c=AFTER.c, w=AFTER.w, relay_w=AFTER.relay_w,
                                    e_u=AFTER.e_u, link_min=AFTER.link_min)
        err = np.abs(run.margin - opt.margin[None]).reshape(args.rounds, -1).max(1)
        s = settle(err)
        relay = np.delete(out[1][:, 0], [src, int(dest[0])]).min()
        beta = robust_beta(run.alpha[-1][..., 0], mean, var, int(dest[0]), src, amin,
                           spec.z, mission.spec.controller.tolerance_e)
        rows.append((a_lp, a_rb, rb_mean, out[0][src, 0], out[1][src, 0], s, beta))
        print(f"{w:3d} {a_lp:6.3f} {a_rb:7.3f} {rb_mean:7.3f} {out[0][src, 0]:7.3f} "
              f"{out[1][src, 0]:7.3f} {opt.margin[src, 0]:8.3f} "
              f"{'never' if s is None else s:>7} {relay:9.4f} {beta:12.3f}")
    arr = np.array([r[:5] for r in rows])
    print(f"range over waypoints: LP {arr[:, 0].min():.2f}-{arr[:, 0].max():.2f}, robust "
          f"{arr[:, 1].min():.2f}-{arr[:, 1].max():.2f}, before {arr[:, 3].min():.2f}-"
          f"{arr[:, 3].max():.2f}, after {arr[:, 4].min():.2f}-{arr[:, 4].max():.2f}")
    print(f"mean after / before: {np.mean(arr[:, 4] / arr[:, 3]):.3f}; mean after - LP: "
          f"{np.mean(arr[:, 4] - arr[:, 0]):+.4f}; waypoints where after < robust: "
          f"{int(np.sum(arr[:, 4] < arr[:, 1]))}, before < robust: {int(np.sum(arr[:, 3] < arr[:, 1]))}")
    betas = np.array([r[6] for r in rows])
    print(f"robust obstacle below 0 at {int(np.sum(betas < 0))} of {len(betas)} waypoints "
          f"(least {betas.min():.3f}): it would hold a robot short of its own waypoint there")
    for name, p in (("before", BEFORE), ("after", AFTER)):
        warm = warm_settles(plan.formations_array(), channel, flows, p, args.rounds // 4)
        print(f"{name}: warm re-settle rounds between consecutive waypoints: median "
              f"{np.median(warm):.0f}, 90th percentile {np.percentile(warm, 90):.0f}, max "
              f"{warm.max()} (the horizon: {args.rounds // 4}), over 20: {(warm > 20).sum()}/{warm.size}")
    settles = [r[5] for r in rows]
    done = [v for v in settles if v is not None]
    print(f"after: settle rounds median {np.median(done) if done else float('nan'):.0f}, max "
          f"{max(done) if done else '-'}, never {sum(v is None for v in settles)}/{len(settles)}")


if __name__ == "__main__":
    main()
