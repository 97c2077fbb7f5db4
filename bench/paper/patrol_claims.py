"""The paper's section 5 claims (hallway patrol), checked against the runs of levine-patrol."""

from __future__ import annotations

import numpy as np
from claim import Claim, a_min

from commsnav.core import metrics
from commsnav.runlog.analysis import RunSet, below_near, patrol_laps

NEAR_A = 6.0  # m: "near A" (A to D, the nearest other location, is 6.75 m)


def patrol_claims(patrol: RunSet) -> list[Claim]:
    """5: laps completed, support stations B, C, D, rate above a_min except near A."""
    trials = patrol.of("hybrid") or patrol.trials
    mission = patrol.mission
    assert mission is not None and mission.spec.task.patrol is not None
    spec = mission.spec.task.patrol
    done = sum(bool(t.meta.get("outcome", {}).get("task_done")) for t in trials)
    laps = patrol_laps(trials, mission)
    out = [Claim("5-a", "5", f"The leader completes all {spec.laps} laps while the network holds",
                 f"{spec.laps} laps of A, B, C, D, E, B, C",
                 f"task done in {done}/{len(trials)} trial(s); {laps.complete} complete laps from "
                 f"{spec.sequence[0]} back to {spec.sequence[0]} in the logs ({trials[0].t[-1]:.0f} s)",
                 "every trial's task_done", bool(done == len(trials)))]
    names = [n for n in mission.map.locations if n in spec.sequence]
    where, ok, moved = [], True, []
    for i, robot in enumerate(mission.spec.robots):
        if robot.role != "support":
            continue
        pts = np.concatenate([t.positions[len(t.t) // 4:, i] for t in trials])
        station = np.median(pts, axis=0)
        dist = {n: float(np.linalg.norm(station - np.asarray(mission.point(n)))) for n in names}
        near = min(dist, key=lambda n: dist[n])
        where.append((near, dist[near], robot.id))
        moved.append(np.mean([metrics.path_length(t.positions[len(t.t) // 4:, i]) for t in trials]))
    got = sorted(n for n, _, _ in where)
    ok = got == ["B", "C", "D"] and all(d < 1.5 for _, d, _ in where)
    out.append(Claim(
        "5-b", "5", "The planner stations the three support robots at B, C and D",
        "text of 5", ", ".join(f"{rid} at {n} ({d:.1f} m off)" for n, d, rid in where)
        + f"; support robots travel {np.mean(moved):.1f} m each after the first quarter of the run",
        "stations nearest B, C, D, each within 1.5 m", bool(ok)))
    prof = laps.profile
    ok_bins = prof.where()
    a = a_min(trials)
    mean_share = float(np.mean(prof.mean[ok_bins] >= a))
    band_share = float(np.mean((prof.mean - prof.sd)[ok_bins] >= a))
    out.append(Claim(
        "5-c", "5", "Along the lap the mean rate, and even the one-sigma band, stay above a_min",
        "Fig. 2b: mean and 1 σ band above the red line (except at A)",
        f"mean >= a_min in {100 * mean_share:.0f}% and mean - 1σ >= a_min in {100 * band_share:.0f}% of "
        f"the lap's {ok_bins.sum()} 0.5 m bins ({laps.laps} laps)",
        "mean in >= 95% and band in >= 90% of the bins", bool(mean_share >= 0.95 and band_share >= 0.90)))
    first = np.asarray(mission.point(spec.sequence[0]))
    total = near = 0.0
    for t in trials:
        keep = t.t >= t.window
        w = metrics.sample_durations(t.t) * keep * (t.rates[:, 0] < t.a_min[0])
        d = np.linalg.norm(t.positions[:, t.task_index] - first, axis=1)
        total += float(w.sum())
        near += float(w[d <= NEAR_A].sum())
    share = near / total if total > 0 else float("nan")
    span = float(sum(t.t[-1] - t.window for t in trials))
    by_place: dict[str, float] = {}
    for t in trials:
        for name, sec in below_near(t, mission).get(t.labels[0], {}).items():
            by_place[name] = by_place.get(name, 0.0) + sec
    ranked = sorted(by_place.items(), key=lambda kv: -kv[1])
    split = ", ".join(f"{n} {100 * v / total:.0f}%" for n, v in ranked)
    out.append(Claim(
        "5-d", "5",
        f"The only place the rate falls below a_min is near {spec.sequence[0]}, where the routing "
        "must re-converge", f"Fig. 2a/2b: the minimum rate is not maintained at {spec.sequence[0]}",
        f"below a_min {total:.1f} s of {span:.0f} s ({100 * total / max(span, 1e-9):.2f}%)"
        + (f"; {100 * share:.0f}% of it within {NEAR_A:g} m of {spec.sequence[0]}; by nearest location: "
           f"{split}" if total > 0 else ""),
        f">= 80% of the time below a_min within {NEAR_A:g} m of {spec.sequence[0]} (and some there)",
        bool(total > 0 and share >= 0.8)))
    return out
