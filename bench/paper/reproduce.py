"""Reproduce the paper's experiments (sections 4.1, 4.2, 5 and the distributed baseline).

    .venv/bin/python bench/paper/reproduce.py [-o DIR] [--trials 10] [--workers 2]

Runs ``commsnav simulate`` (in subprocesses) at the paper's scale:

* section 4.1 and the distributed baseline: levine-corner, hybrid, centralized and distributed,
  ``--trials`` each, all on ONE plan (simulate plans once per invocation);
* section 4.2: levine-stall on that same plan, every system, ``--trials`` each (paired with the
  corner trials of the same number, hence the same seed and world), and the variant
  ``levine-stall-support3.yaml`` beside this script, in which the corner relay stalls instead
  (levine-stall's robot reaches the trigger only near the end of the drive, see that file);
* section 5: levine-patrol, 20 laps, hybrid, ``--patrol-trials`` trials; if the patrol does not
  run, that is said loudly and the rest goes on.

Then it writes ``DIR/report/`` (``commsnav report`` over all runs, with animations of the stall
runs), ``DIR/claims.md`` and ``DIR/claims.json`` (every claim, computed from the runs by
``claims.py``) and ``DIR/reproduction.md`` (command, date, timings, the claims table).
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from claims import all_claims, claims_markdown  # noqa: E402

from commsnav.cli.commands_report import build_report  # noqa: E402
from commsnav.runlog.analysis import load_runs  # noqa: E402


def simulate(args: list[str], log: list[str]) -> tuple[int, str, float]:
    """Run ``commsnav simulate ARGS``; returns (exit code, stderr, wall seconds)."""
    cmd = [sys.executable, "-m", "commsnav.cli.app", "simulate", *args]
    print(f"$ commsnav simulate {shlex.join(args)}", flush=True)
    started = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - started
    print(proc.stdout, end="", flush=True)
    if proc.returncode != 0:
        print(proc.stderr, end="", file=sys.stderr, flush=True)
    log.append(f"`commsnav simulate {shlex.join(args)}`: exit {proc.returncode}, {wall:.0f} s")
    return proc.returncode, proc.stderr.strip(), wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="output directory (default runs/paper-DATE)")
    parser.add_argument("--trials", type=int, default=10, help="trials per system (sections 4.1, 4.2)")
    parser.add_argument("--patrol-trials", type=int, default=1, help="trials of the 20-lap patrol")
    parser.add_argument("--workers", type=int, default=2, help="parallel trial processes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the plan and the trials")
    parser.add_argument("--no-animate", action="store_true", help="skip the GIFs of the stall runs")
    parser.add_argument("--duration", type=float, default=None,
                        help="cap every trial at S simulated s (smoke tests; not the paper's scale)")
    args = parser.parse_args()
    out: Path = args.output or Path("runs") / f"paper-{datetime.now():%Y%m%d-%H%M%S}"
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    log: list[str] = []
    cap = [] if args.duration is None else ["--duration", str(args.duration)]
    common = ["--trials", str(args.trials), "--workers", str(args.workers), "--seed", str(args.seed), *cap]
    corner, stall, variant, patrol = out / "corner", out / "stall", out / "stall-support3", out / "patrol"

    print("== section 4.1 (and the distributed baseline): levine-corner, all systems, one plan", flush=True)
    code, err, _ = simulate(["levine-corner", "--system", "all", *common, "-o", str(corner)], log)
    if code != 0:
        print(f"levine-corner failed (exit {code}): {err}", file=sys.stderr)
        return code
    print("== section 4.2: levine-stall on the same plan", flush=True)
    # The stall missions are the corner's plus an event: their digests differ, so the corner's plan
    # is accepted with --ignore-digest, which still checks robots, starts, flows and channel.
    same_plan = ["--plan", str(corner / "plan.json"), "--ignore-digest"]
    code, err, _ = simulate(["levine-stall", *same_plan, "--system", "all", *common, "-o", str(stall)], log)
    dirs = [corner] + ([stall] if code == 0 else [])
    print("== section 4.2, variant: the corner relay (support3) stalls mid-hallway, same plan", flush=True)
    code, err, _ = simulate([str(HERE / "levine-stall-support3.yaml"), *same_plan,
                             "--system", "all", *common, "-o", str(variant)], log)
    dirs += [variant] if code == 0 else []
    print("== section 5: levine-patrol, 20 laps", flush=True)
    code, err, _ = simulate(["levine-patrol", "--system", "hybrid", "--trials", str(args.patrol_trials),
                             "--workers", str(args.workers), "--seed", str(args.seed), *cap,
                             "-o", str(patrol)], log)
    patrol_problem = None
    if code == 0:
        dirs.append(patrol)
    else:
        last = err.splitlines()[-1] if err else "no message"
        patrol_problem = f"commsnav simulate levine-patrol failed (exit {code}): {last}"
        banner = "!" * 78
        print(f"{banner}\nSECTION 5 NOT REPRODUCED: {patrol_problem}\nThe other sections go on.\n{banner}",
              file=sys.stderr, flush=True)

    print("== report and claims", flush=True)
    t0 = time.perf_counter()
    result = build_report(dirs, out / "report", animate=not args.no_animate,
                          animate_runs=["levine-stall", "levine-stall-support3"],
                          animate_systems=["hybrid", "centralized"])
    log.append(f"report: {len(result.figures)} figures, {time.perf_counter() - t0:.0f} s")
    claims = all_claims(load_runs(dirs), patrol_problem)
    table = claims_markdown(claims)
    (out / "claims.md").write_text(table + "\n")
    (out / "claims.json").write_text(json.dumps([c.to_dict() for c in claims], indent=2) + "\n")
    total = time.perf_counter() - started
    command = "python bench/paper/reproduce.py " + shlex.join(sys.argv[1:])
    held = sum(c.holds is True for c in claims)
    text = [
        "# Reproduction of the paper's experiments", "",
        f"Command: `{command}`  ", f"Date: {datetime.now().astimezone():%Y-%m-%d %H:%M %Z}  ",
        f"Wall time: {total / 60:.1f} min  ",
        f"Claims holding: {held} of {len(claims)} ({sum(c.holds is None for c in claims)} not measured)", "",
        "## Steps", "", *[f"- {line}" for line in log], "",
        *( [f"**Section 5 not reproduced:** {patrol_problem}", ""] if patrol_problem else []),
        "## Claims", "", table, "", "Figures and tables: [report/report.md](report/report.md).", "",
    ]
    (out / "reproduction.md").write_text("\n".join(text))
    print(table)
    print(f"\n{held} of {len(claims)} claims hold; written to {out / 'reproduction.md'} "
          f"in {total / 60:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
