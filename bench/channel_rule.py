"""Apply the rule of docs/missions.md that fixes the bundled Levine missions' radio strength L0.

    .venv/bin/python bench/channel_rule.py [--missions levine-corner levine-stall levine-patrol]

For every candidate ``l0_dbm`` on the 1 dB grid from -53 to -23 dBm (ascending), plan the
mission with seed 0 and read the robust slack at every waypoint (the planner's own routing
solve, re-checked here with the routing solver); the rule's choice is the first candidate
whose plan exists and whose weakest waypoint has a slack of at least twice the planning
margin. The search stops there. For information only (the rule does not look at it), the
chosen plan's own routing is replayed statically in the shared medium at every waypoint
formation (the model's mean channel, no fading, no mismatch, no control traffic) and the
delivered rate at the weakest waypoint and the lowest over all waypoints are printed.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from commsnav.core.channel import pair_distances, wall_crossings
from commsnav.core.errors import CommsnavError
from commsnav.core.mission import Mission
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.team import routing_spec
from commsnav.core.mission.variants import with_channel
from commsnav.core.planner import plan_mission
from commsnav.core.planner.plan import Plan
from commsnav.core.routing.solver import RoutingSolver
from commsnav.core.sim.medium import SharedMedium
from commsnav.core.sim.radio import MediumConfig
from commsnav.core.sim.truth import LinkState

GRID = np.arange(-53.0, -22.0, 1.0)
REPLAY_SLOTS = 3000


def slacks(mission: Mission, plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """(the plan's recorded slack per waypoint, the same re-solved here)."""
    solver = RoutingSolver(routing_spec(mission))
    channel = mission.channel()
    forms, back = unique_formations(plan)
    margin = mission.spec.planner.margin
    again = np.array([solver.solve(*channel.matrices(f), margin).slack for f in forms])
    return plan.slack_array(), again[back]


def unique_formations(plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """The distinct waypoint formations (a patrol repeats its laps) and the index of each."""
    forms = plan.formations_array()
    keys = np.round(forms.reshape(len(forms), -1), 6)
    _, first, back = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return forms[first], back.ravel()


def replay(mission: Mission, plan: Plan) -> np.ndarray:
    """Delivered rate of the plan's routing in the shared medium at every waypoint (static)."""
    sim = mission.spec.simulation
    channel = mission.channel()
    config = MediumConfig.from_spec(sim.medium, channel.noise_dbm, sim.packet_rate)
    spec = routing_spec(mission)
    flows = [(f.source, f.destination) for f in spec.flows]
    forms, back = unique_formations(plan)
    _, first = np.unique(back, return_index=True)
    alphas = plan.alpha_array()[first]
    out = []
    for w, (x, alpha) in enumerate(zip(forms, alphas, strict=True)):
        n = len(x)
        dist = pair_distances(x[None])[0]
        crossed = wall_crossings(x[None], channel.walls, channel.wall_weights)[0]
        mean, _ = channel.rate_of(dist, crossed)
        snr = 10.0 ** (channel.snr_db(dist, crossed) / 10.0)
        np.fill_diagonal(mean, 0.0)
        np.fill_diagonal(snr, 0.0)
        medium = SharedMedium(n, flows, 200, config, np.random.default_rng(w), channel.mean_at_sinr,
                              lambda *a: None)
        medium.set_links(LinkState(mean, np.zeros((n, n)), mean.copy(), snr))
        got = sum(medium.advance(alpha, np.ones(n, bool), 3, 0.0) for _ in range(REPLAY_SLOTS // 3))
        out.append(float(np.min(got / REPLAY_SLOTS)))
    return np.array(out)[back]


def apply_rule(name: str) -> None:
    """Print every candidate until the rule's choice, then the choice and the replay."""
    base = load_mission(name)
    margin = base.spec.planner.margin
    print(f"## {name}: margin {margin}, rule: weakest waypoint slack >= {2 * margin:.2f}")
    print(f"{'l0_dbm':>7} {'plan':>10} {'waypoints':>9} {'weakest slack':>13} {'re-solved':>9} {'median':>7}")
    for l0 in GRID:
        mission = with_channel(base, l0_dbm=float(l0))
        t0 = time.perf_counter()
        try:
            plan = plan_mission(mission, seed=0)
        except CommsnavError as exc:
            print(f"{l0:>7.0f} {'none':>10} {'':>9} {'':>13} {'':>9} {'':>7}  ({type(exc).__name__}, "
                  f"{time.perf_counter() - t0:.0f} s)")
            continue
        recorded, again = slacks(mission, plan)
        w = int(np.argmin(recorded))
        print(f"{l0:>7.0f} {'found':>10} {len(recorded):>9} {recorded[w]:>13.3f} {again[w]:>9.3f} "
              f"{np.median(recorded):>7.3f}")
        if recorded.min() >= 2 * margin:
            rates = replay(mission, plan)
            print(f"rule's choice: l0_dbm = {l0:.0f} (weakest waypoint {w} of {len(recorded)}, slack "
                  f"{recorded[w]:.3f}; slack along the plan {np.percentile(recorded, 10):.2f}-"
                  f"{np.percentile(recorded, 90):.2f} (10th-90th percentile))")
            print(f"information only: the plan's routing replayed in the shared medium delivers "
                  f"{rates[w]:.3f} at the weakest waypoint, {rates.min():.3f} at its worst waypoint "
                  f"({int(np.argmin(rates))}), median {np.median(rates):.3f}; a_min "
                  f"{min(f.a_min for f in mission.spec.flows)}\n")
            return
    print("no candidate qualifies: the radio stays at -43 dBm\n")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--missions", nargs="+",
                        default=["levine-corner", "levine-stall", "levine-patrol"])
    for name in parser.parse_args().missions:
        apply_rule(name)


if __name__ == "__main__":
    main()
