"""The paper's claims (sections 3.2, 4 and 5), each checked by code against the runs.

Every claim is a :class:`Claim`: what the paper says and shows, what we measured (numbers
computed here from the run logs, through ``commsnav.runlog.analysis``), the criterion used to
call it, and whether it holds (None when the runs needed are missing).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from claim import Claim, a_min, missing
from patrol_claims import patrol_claims

from commsnav.core import metrics
from commsnav.runlog.analysis import (
    RunSet,
    event_intervals,
    rate_by_distance,
)
from commsnav.runlog.reader import TrialLog

DIVERGE = 0.10  # mean |rate difference| that counts as two runs diverging
MARGINAL = 0.15  # a mean rate within this of a_min is "marginally meeting the requirement"


def _run(runs: list[RunSet], mission: str) -> RunSet | None:
    return next((r for r in runs if r.mission_name == mission), None)


def band_above(corner: RunSet) -> Claim:
    """4.1: the hybrid's one-sigma band stays above a_min."""
    h = corner.of("hybrid")
    prof = rate_by_distance(h)
    ok = prof.where()
    lower = (prof.mean - prof.sd)[ok]
    a = a_min(h)
    worst = int(np.argmin(lower))
    share = float(np.mean(lower >= a))
    return Claim(
        "4.1-a", "4.1", "Hybrid: even the one-sigma band of the rate stays above a_min",
        "Fig. 1c: hybrid mean - 1 sigma above 0.5 over the whole drive",
        f"lowest mean - 1σ = {lower[worst]:.2f} at {prof.x[ok][worst]:.1f} m; band above a_min in "
        f"{100 * share:.0f}% of the {ok.sum()} 0.5 m bins; lowest mean {np.min(prof.mean[ok]):.2f}",
        f"mean - 1σ >= a_min = {a:g} in every bin", bool(share == 1.0),
    )


def narrower_band(corner: RunSet) -> Claim:
    """4.1: the centralized system's spread is much less than the hybrid's."""
    ph, pc = rate_by_distance(corner.of("hybrid")), rate_by_distance(corner.of("centralized"))
    sh, sc = float(np.nanmedian(ph.sd)), float(np.nanmedian(pc.sd))
    ratio = sc / sh if sh > 0 else float("inf")
    return Claim(
        "4.1-b", "4.1", "The centralized system's one-sigma spread is much less than the hybrid's",
        "Fig. 1c: narrow centralized envelope, wide hybrid envelope",
        f"median σ over distance bins: centralized {sc:.3f}, hybrid {sh:.3f} (ratio {ratio:.2f})",
        "centralized median σ < 0.75 × hybrid's", bool(ratio < 0.75),
    )


def diverge_at_12m(corner: RunSet) -> Claim:
    """4.1: after ~12 m the centralized rate drops to marginal, the hybrid's stays well above."""
    ph, pc = rate_by_distance(corner.of("hybrid")), rate_by_distance(corner.of("centralized"))
    a = a_min(corner.of("hybrid"))
    after_h = float(np.nanmean(ph.mean[ph.where(12.0)]))
    after_c = float(np.nanmean(pc.mean[pc.where(12.0)]))
    before_c = float(np.nanmean(pc.mean[pc.where(2.0, 12.0)]))
    n = min(len(ph.x), len(pc.x))
    gap = ph.mean[:n] - pc.mean[:n]
    ahead = np.flatnonzero(np.convolve(gap > DIVERGE, np.ones(4), "valid") == 4)
    where = f"hybrid ahead by > {DIVERGE:g} from {ph.x[ahead[0]]:.1f} m" if len(ahead) else \
        f"hybrid never ahead by > {DIVERGE:g} for 2 m"
    holds = after_c - a <= MARGINAL and after_h > after_c + 0.05
    return Claim(
        "4.1-c", "4.1", "Beyond ~12 m the centralized rate drops to marginally meeting a_min while "
        "the hybrid's stays well above", "Fig. 1c: the curves diverge at 12 m; centralized near 0.5",
        f"mean rate beyond 12 m: centralized {after_c:.2f} (before: {before_c:.2f}), hybrid "
        f"{after_h:.2f}; {where}",
        f"centralized beyond 12 m within {MARGINAL:g} of a_min and hybrid > centralized + 0.05",
        bool(holds),
    )


def both_reach_goal(corner: RunSet) -> Claim:
    """4.1: both systems complete the task in every trial (repeatable, nearly identical trials)."""
    parts, ok = [], True
    for system in ("hybrid", "centralized"):
        trials = corner.of(system)
        done = [t.meta.get("outcome", {}).get("task_done") for t in trials]
        times = [t.meta["outcome"]["time_to_goal"] for t, d in zip(trials, done, strict=True) if d]
        parts.append(f"{system} {sum(map(bool, done))}/{len(trials)}"
                     + (f" in {np.mean(times):.0f}±{np.std(times):.0f} s" if times else ""))
        ok &= all(done)
    return Claim("4.1-d", "4.1", "Both systems reach the goal in every trial",
                 "ten trials per system, all completing the drive", "; ".join(parts),
                 "every trial's task_done", bool(ok))


def _spread(trials: list[TrialLog]) -> float:
    """Mean distance of the mobile robots' paths (resampled by arc length) from their mean path."""
    per_robot = []
    moving = [i for i in range(len(trials[0].ids)) if np.ptp(trials[0].positions[:, i], axis=0).max() > 0.5]
    for i in moving:
        paths = []
        for t in trials:
            xy = t.positions[:, i]
            s = metrics.cumulative_distance(xy)
            u = np.linspace(0, s[-1], 200)
            paths.append(np.stack([np.interp(u, s, xy[:, 0]), np.interp(u, s, xy[:, 1])], axis=1))
        arr = np.asarray(paths)
        per_robot.append(float(np.linalg.norm(arr - arr.mean(axis=0), axis=2).mean()))
    return float(np.mean(per_robot)) if per_robot else float("nan")


def paths_vary(corner: RunSet) -> Claim:
    """4.1: hybrid trajectories differ between trials, the centralized ones do not."""
    sh, sc = _spread(corner.of("hybrid")), _spread(corner.of("centralized"))
    return Claim(
        "4.1-e", "4.1", "The hybrid's robots deviate to optimise locally, so their paths differ from "
        "trial to trial; the centralized paths are tightly controlled", "text of 4.1",
        f"mean distance of a robot's path from its mean path over trials: hybrid {sh:.2f} m, "
        f"centralized {sc:.2f} m", "hybrid spread > 2 × centralized spread", bool(sh > 2 * sc),
    )


def distributed_stuck(corner: RunSet) -> Claim:
    """3.2: the purely distributed system gets stuck in local minima in a complex map."""
    trials = corner.of("distributed")
    done = sum(bool(t.meta.get("outcome", {}).get("task_done")) for t in trials)
    assert corner.mission is not None
    goal = np.asarray(corner.mission.point((corner.mission.spec.task.goals or [])[0].at))
    left = [float(np.linalg.norm(t.positions[-1, t.task_index] - goal)) for t in trials]
    travelled = [metrics.path_length(t.positions[:, t.task_index]) for t in trials]
    return Claim(
        "3.2", "3.2/4", "A purely distributed system cannot avoid local minima in a complex map and "
        "does not reach the desired formation", "text of 3.2 (no figure)",
        f"distributed reached the goal in {done}/{len(trials)} trials; sensing robot ends "
        f"{np.mean(left):.1f}±{np.std(left):.1f} m from the goal after travelling "
        f"{np.mean(travelled):.0f} m in {trials[0].t[-1]:.0f} s",
        "no distributed trial reaches the goal", bool(done == 0),
    )


def _pairs(stall: RunSet, base: RunSet, system: str) -> list[tuple[TrialLog, TrialLog, tuple[float, float]]]:
    """(with stall, without, stall interval) for trials of the same number, with a stall."""
    by_n = {t.trial: t for t in base.of(system)}
    out = []
    for s in stall.of(system):
        spans = event_intervals(s)
        if spans and s.trial in by_n:
            out.append((s, by_n[s.trial], spans[0]))
    return out


def _diff(a: TrialLog, b: TrialLog, lo: float, hi: float, signed: bool = False) -> float:
    """Mean over [lo, hi) of |rate_a - rate_b| (or of rate_b - rate_a, the drop of a below b)."""
    grid = np.arange(lo, hi, 0.1)
    if len(grid) == 0:
        return float("nan")
    d = np.interp(grid, b.t, b.rates[:, 0]) - np.interp(grid, a.t, a.rates[:, 0])
    return float(np.mean(d if signed else np.abs(d)))


def _below(trial: TrialLog, lo: float, hi: float) -> float:
    keep = (trial.t >= max(lo, trial.window)) & (trial.t < hi)
    w = metrics.sample_durations(trial.t)
    return float(w[keep & (trial.rates[:, 0] < trial.a_min[0])].sum())


def _nanmean(values: list[float]) -> float:
    finite = [v for v in values if np.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def largest_excursion(xy: np.ndarray) -> float:
    """How far a robot got from its first position, over a window of positions (T, 2).

    Not the path length: a robot held in place that jitters by centimetres has a long path
    and has still halted (claim 4.2-e).
    """
    return float(np.max(np.linalg.norm(xy - xy[0], axis=1))) if len(xy) else 0.0


def _stall_stats(stall: RunSet, base: RunSet, system: str) -> dict[str, float] | None:
    """Paired statistics of a system's runs with and without the stall (None without pairs)."""
    pairs = _pairs(stall, base, system)
    if not pairs:
        return None
    rows = []
    for s, b, (t0, t1) in pairs:
        end = min(t1, float(b.t[-1]), float(s.t[-1]))  # both runs still going
        k = s.task_index

        def moved(trial: TrialLog, lo: float = t0, hi: float = end, k: int = k) -> float:
            return largest_excursion(trial.positions[(trial.t >= lo) & (trial.t <= hi), k])

        post = s.t >= t1
        rows.append({
            "pre": _diff(s, b, s.window, t0), "during": _diff(s, b, t0, end),
            "drop": _diff(s, b, t0, end, signed=True),
            "overlap": max(0.0, end - t0), "below": _below(s, t0, t1), "below_base": _below(b, t0, end),
            "below_overlap": _below(s, t0, end), "moved": moved(s), "moved_base": moved(b),
            "start": t0, "length": t1 - t0,
            "after": float(np.mean(s.rates[post, 0] >= s.a_min[0])) if post.sum() > 1 else float("nan"),
            "done": float(bool(s.meta.get("outcome", {}).get("task_done"))),
            "t_goal": float(s.meta.get("outcome", {}).get("time_to_goal") or np.nan),
            "t_goal_base": float(b.meta.get("outcome", {}).get("time_to_goal") or np.nan),
        })
    out = {key: _nanmean([r[key] for r in rows]) for key in rows[0]}
    out["n"] = float(len(rows))
    out["done"] = float(sum(r["done"] for r in rows))
    return out


def stall_claims(stall: RunSet, base: RunSet, tag: str = "4.2") -> list[Claim]:
    """4.2: before the stall the runs agree; under it the centralized diverges, the hybrid not."""
    sc, sh = _stall_stats(stall, base, "centralized"), _stall_stats(stall, base, "hybrid")
    name = "" if stall.mission_name == "levine-stall" else f"[{stall.mission_name}] "
    if sc is None and sh is None:
        return [missing(tag, "4.2", f"{name}stall vs no stall", "Fig. 1d/1e", "no paired stall runs")]

    def when(s: dict[str, float]) -> str:
        return (f"stall {s['start']:.0f}-{s['start'] + s['length']:.0f} s in the log, the no-stall run "
                f"overlaps it {s['overlap']:.0f} s")

    def under(s: dict[str, float]) -> str:
        return (f"over the overlap mean |Δrate| {s['during']:.3f}, mean drop (no-stall minus stall) "
                f"{s['drop']:+.3f}; below a_min during the stall "
                f"{s['below']:.1f} s (over the overlap {s['below_overlap']:.1f} s, no-stall run "
                f"{s['below_base']:.1f} s); time to goal {s['t_goal']:.0f} s vs {s['t_goal_base']:.0f} s")

    out = []
    if sc and sh:
        out.append(Claim(
            f"{tag}-a", "4.2", f"{name}Before the stall the runs with and without it agree, for both systems",
            "Fig. 1d/1e: red and blue lines coincide before the shaded region",
            f"mean |Δrate| before the stall: centralized {sc['pre']:.3f}, hybrid {sh['pre']:.3f} "
            f"({sc['n']:.0f} and {sh['n']:.0f} trial pairs, same seeds)", "both < 0.02",
            bool(sc["pre"] < 0.02 and sh["pre"] < 0.02)))
    if sc:
        diverged = sc["drop"] >= DIVERGE or sc["below"] >= 5.0
        out.append(Claim(
            f"{tag}-b", "4.2", f"{name}Under the stall the centralized rate diverges from its no-stall run",
            "Fig. 1d: the red line falls away from the blue during the stall",
            f"{when(sc)}; {under(sc)}",
            f"mean drop over the overlap >= {DIVERGE:g}, or >= 5 s below a_min during the stall",
            bool(diverged)))
        out.append(Claim(
            f"{tag}-c", "4.2", f"{name}After the stall the centralized rate returns to the desired value",
            "Fig. 1d: after the shaded region the red line is back above a_min",
            f"share of post-stall samples at or above a_min {sc['after']:.2f}; goal reached "
            f"{sc['done']:.0f}/{sc['n']:.0f}", "share >= 0.95 and every trial reaches the goal",
            bool(sc["after"] >= 0.95 and sc["done"] == sc["n"]) if np.isfinite(sc["after"]) else None))
    if sh:
        out.append(Claim(
            f"{tag}-d", "4.2",
            f"{name}Under the stall the hybrid's rate does not diverge: its performance never suffers",
            "Fig. 1e: red and blue lines agree, above a_min, through the stall",
            f"{when(sh)}; {under(sh)}",
            f"mean |Δrate| < {DIVERGE:g} and below a_min no longer than without the stall (+1 s)",
            bool(sh["during"] < DIVERGE and sh["below_overlap"] <= sh["below_base"] + 1.0)))
        out.append(Claim(
            f"{tag}-e", "4.2", f"{name}Under the stall the hybrid's sensing robot halts",
            "text of 4.2: 'the sensing robot halting its motion'",
            f"sensing robot got at most {sh['moved']:.1f} m from where it was when the stall began, over "
            f"the overlap, vs {sh['moved_base']:.1f} m in the no-stall run at the same times",
            "largest excursion < 25% of the no-stall one (or < 1 m)",
            bool(sh["moved"] < max(1.0, 0.25 * sh["moved_base"]))))
    return out


def all_claims(runs: list[RunSet], patrol_problem: str | None = None) -> list[Claim]:
    """Every claim, from the runs of levine-corner, levine-stall and levine-patrol."""
    corner, stall = _run(runs, "levine-corner"), _run(runs, "levine-stall")
    patrol = _run(runs, "levine-patrol")
    claims: list[Claim] = []
    checks: list[Callable[[RunSet], Claim]] = [band_above, narrower_band, diverge_at_12m, both_reach_goal,
                                               paths_vary, distributed_stuck]
    if corner is None:
        claims.append(missing("4.1", "4.1", "system comparison", "Fig. 1c", "no levine-corner run"))
    else:
        claims += [check(corner) for check in checks]
    if stall is not None and corner is not None:
        claims += stall_claims(stall, corner)
    else:
        claims.append(missing("4.2", "4.2", "dynamic response", "Fig. 1d/1e", "no levine-stall run"))
    variant = _run(runs, "levine-stall-support3")
    if variant is not None and corner is not None:
        claims += stall_claims(variant, corner, "4.2'")
    if patrol is not None and patrol.mission is not None:
        claims += patrol_claims(patrol)
    else:
        claims.append(missing("5", "5", "patrol", "Fig. 2", patrol_problem or "no levine-patrol run"))
    return claims


def claims_markdown(claims: list[Claim]) -> str:
    """The claims as a markdown table."""
    mark = {True: "**yes**", False: "**no**", None: "n/a"}
    lines = ["| # | claim | the paper shows | measured here | criterion | holds |",
             "|---|---|---|---|---|---|"]
    for c in claims:
        cells = [c.id, c.claim, c.paper, c.measured, c.criterion, mark[c.holds]]
        lines.append("| " + " | ".join(x.replace("|", "\\|") for x in cells) + " |")
    return "\n".join(lines)
