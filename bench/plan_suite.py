"""Planner suite benchmark: plan every generated building, re-verify every plan.

    .venv/bin/python bench/plan_suite.py [--count N] [--sections generated "new families"
        held-out real] [--time-limit S] [--no-verify] [--no-memory]

Sections: the generated suite (seed 0, 48 buildings of bench/maps/buildings.KINDS), the new
families (seed 0, 15 buildings of NEW_KINDS: ring corridors with rooms, deep rooms, open-plan
floors), the held-out part (seed 1, 24 buildings, one in three of NEW_KINDS; not looked at
while tuning) and the real SLAM maps (bench/maps/real, timed from loading). Generates the
suite (bench/maps/suite.py; each instance's witness formation confirmed by the
cvxpy oracle), plans each instance with the mission's default time limit (seed 0), re-verifies
every plan with the independent oracle of the tests (tests/plan_oracle.py: geometry every
``resolution`` metres, cvxpy routing at every checked formation), and prints one line per
instance, then the success rate, the median and 95th-percentile planning time and the median
SOCP solves and waypoints per plan, and the failures by class of map, per section and
overall; then a memory probe (the willow map at 0.05 m/px, 60 x 60 m: peak RSS by
resource.getrusage). levine-corner is planned in the same process before and after as the
baseline (a loaded machine shows in both), and ``uptime`` is printed before and after.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench" / "maps"))
sys.path.insert(0, str(ROOT / "tests"))

from plan_oracle import oracle_check  # noqa: E402
from suite import instance  # noqa: E402

from commsnav.core.errors import CommsnavError  # noqa: E402
from commsnav.core.mission.loader import load_mission  # noqa: E402
from commsnav.core.planner import plan_mission  # noqa: E402


def baseline() -> float:
    """Median planning time of levine-corner over seeds 0-2 (printed with each plan's size)."""
    mission = load_mission("levine-corner")
    times = []
    for seed in range(3):
        t0 = time.perf_counter()
        plan = plan_mission(mission, seed=seed)
        times.append(time.perf_counter() - t0)
        print(f"  levine-corner seed {seed}: {times[-1]:.2f} s, {len(plan.times)} waypoints, "
              f"{plan.statistics.routing_solves} SOCPs, {plan.times[-1]:.1f} s schedule")
    return float(np.median(times))


SECTIONS = {  # name -> (seed, count, family, prefix); "held-out" is never looked at when tuning
    "generated": (0, 48, "old", "b"),
    "new families": (0, 15, "new", "n"),
    "held-out": (1, 24, "mixed", "h"),
}


def _instances(section: str, count: int | None, tmp: Path) -> list[tuple[str, Path, str]]:
    """(name, mission path, kind) of a section's instances."""
    from buildings import KINDS, NEW_KINDS

    seed, n, fam, prefix = SECTIONS[section]
    out = []
    for k in range(n if count is None else min(n, count)):
        family = KINDS if fam == "old" or (fam == "mixed" and k % 3 != 2) else NEW_KINDS
        inst, path, _ = instance(seed, k, tmp, family, prefix)
        out.append((inst.name, path, "+".join(inst.kinds)))
    return out


def _real(tmp: Path) -> list[tuple[str, Path, str]]:
    from real_missions import MISSIONS

    return [(name, ROOT / "bench" / "maps" / "real" / f"{name}.yaml", f"real {m}")
            for name, (m, _) in MISSIONS.items()]


def run_one(name: str, path: Path, kind: str, time_limit: float | None, verify: bool
            ) -> tuple[bool, float, str]:
    """Load (timed: loading counts, as on the command line) and plan one mission."""
    t0 = time.perf_counter()
    try:
        mission = load_mission(path)
        plan = plan_mission(mission, seed=0, time_limit=time_limit, started=time.monotonic()
                            - (time.perf_counter() - t0))
    except CommsnavError as exc:
        dt = time.perf_counter() - t0
        print(f"{name:<22} FAIL {dt:6.2f} s {kind:<32} {str(exc)[:160]}", flush=True)
        return False, dt, kind
    dt = time.perf_counter() - t0
    verdict = "skipped"
    if verify:
        try:
            oracle_check(mission, plan)
            verdict = "verified"
        except AssertionError as exc:
            print(f"{name:<22} ORACLE REJECTS {kind}: {str(exc)[:160]}", flush=True)
            return False, dt, kind + " (oracle)"
    print(f"{name:<22} ok   {dt:6.2f} s {kind:<32} {len(mission.mobile)} mobile, "
          f"{plan.statistics.routing_solves} SOCPs, {len(plan.times)} waypoints, {verdict}, "
          f"deadline stages {plan.statistics.deadline_stages or '-'}", flush=True)
    return True, dt, kind


def memory_probe(resolution: float = 0.05) -> None:
    """Peak memory of loading and planning willow-north upsampled to ``resolution``.

    The willow map (0.1 m/px, 56.6 x 60.8 m) is repeated 2 x 2 per pixel: a 60 x 60 m map at
    0.05 m/px (1132 x 1216 pixels). Run in a child process; its peak RSS is printed.
    """
    import resource
    import subprocess

    code = (
        "import sys, time, resource, tempfile, shutil, yaml, numpy as np\n"
        "from pathlib import Path\nfrom PIL import Image\n"
        "from commsnav.core.mission.loader import load_mission\n"
        "from commsnav.core.planner import plan_mission\n"
        "from commsnav.core.errors import CommsnavError\n"
        f"real = Path({str(ROOT / 'bench' / 'maps' / 'real')!r})\n"
        "tmp = Path(tempfile.mkdtemp())\n"
        "img = np.array(Image.open(real / 'willow.png'))\n"
        "Image.fromarray(img.repeat(2, 0).repeat(2, 1)).save(tmp / 'willow.png')\n"
        "doc = yaml.safe_load((real / 'willow.yaml').read_text())\n"
        f"doc['resolution'] = {resolution}\n"
        "(tmp / 'willow.yaml').write_text(yaml.safe_dump(doc))\n"
        "shutil.copy(real / 'willow-north.yaml', tmp / 'willow-north.yaml')\n"
        "t0 = time.perf_counter()\nm = load_mission(tmp / 'willow-north.yaml')\n"
        "t1 = time.perf_counter()\n"
        "try:\n    plan_mission(m, seed=0); ok = 'planned'\n"
        "except CommsnavError as exc:\n    ok = 'no plan: ' + str(exc)[:100]\n"
        "rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024\n"
        "print(f'{img.shape[1]*2} x {img.shape[0]*2} px: load {t1-t0:.2f} s, total "
        "{time.perf_counter()-t0:.2f} s, {ok}; peak RSS {rss:.0f} MB')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=False)
    print("memory probe (willow at 0.05 m/px):", out.stdout.strip() or out.stderr[-400:])
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"  peak RSS of the child (getrusage RUSAGE_CHILDREN): {child:.0f} MB")


def _report(title: str, rows: list[tuple[bool, float, str]], before: float) -> None:
    ok = [dt for good, dt, _ in rows if good]
    n = len(rows)
    line = f"{title}: {len(ok)}/{n} = {100.0 * len(ok) / max(n, 1):.1f}%"
    if ok:
        line += (f", median {np.median(ok):.2f} s, p95 {np.percentile(ok, 95):.2f} s, "
                 f"max {max(ok):.2f} s (x{np.median(ok) / before:.1f} levine-corner)")
    print(line)
    kinds = Counter(k.split(" (")[0] for _, _, k in rows)
    fails = Counter(k for good, _, k in rows if not good)
    for kind in sorted(kinds):
        if fails[kind]:
            print(f"    failed: {kind} x{fails[kind]} of {kinds[kind]}")


def main() -> None:
    """Run the suite and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=None, help="at most this many per section")
    parser.add_argument("--sections", nargs="*", default=[*SECTIONS, "real"])
    parser.add_argument("--time-limit", type=float, default=None)
    parser.add_argument("--no-verify", action="store_true", help="skip the oracle re-check")
    parser.add_argument("--no-memory", action="store_true", help="skip the memory probe")
    args = parser.parse_args()
    os.system("uptime")  # the machine's load, for reading the times
    before = baseline()
    print(f"levine-corner (baseline, median of 3): {before:.2f} s")
    results: dict[str, list[tuple[bool, float, str]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for section in args.sections:
            print(f"--- {section}", flush=True)
            items = (_real(Path(tmp)) if section == "real"
                     else _instances(section, args.count, Path(tmp)))
            results[section] = [run_one(n, p, k, args.time_limit, not args.no_verify)
                                for n, p, k in items]
    after = baseline()
    print(f"levine-corner (baseline again): {after:.2f} s")
    os.system("uptime")
    for section, rows in results.items():
        _report(section, rows, before)
    every = [r for rows in results.values() for r in rows]
    _report("all", every, before)
    if not args.no_memory:
        memory_probe()


if __name__ == "__main__":
    main()
