"""A held-out set of hostile inputs: drawn once from a fixed seed, run once, never tuned against.

The inputs are drawn from the classes of the second hostile round (docs/testing.md) by a
generator that the test suite does not share: markup and emoji codes in every text field of a
mission and a sweep file, path-like sweep names, booleans in numeric fields of missions, maps
and sweep files, special files as every file argument, outputs that are inputs, empty and blank
output paths, and stdout that is full, closed or a broken pipe. Each runs the real CLI in a
child process, in a fresh directory. A kept promise: exit 0, 2, 3 or 141 (a broken pipe), no
traceback and no "internal error", and nothing written outside the directory it runs in.

Usage::

    .venv/bin/python bench/hostile_heldout.py            # prints one line per failure and the tally
    .venv/bin/python bench/hostile_heldout.py --count 60 --seed 2027
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
COMMSNAV = [sys.executable, "-c", "from commsnav.cli.app import main; main()"]
TEXTS = ["[/b]", "[/ ]", "[i]", ":thumbs_up:", "local:xyz:", "[link=http://x]", "\\[q]", "[on red]", ":x:y:",
         "]]", "[[", "[/link]", "~x~", "$HOME", "`id`", "%(x)s"]
PATHS = ["../../h", "/tmp/heldout-escape", "..", "a/../../b", "~", ".hidden", "-o", "a\\b", "C:\\x", "//"]
SPECIAL = ["/dev/zero", "/dev/urandom", "/dev/full", "/proc/self/status", "FIFO", "DIR", "LINK_ZERO", "/"]


def _mission() -> dict:
    doc = yaml.safe_load((ROOT / "missions" / "lab-tee.yaml").read_text())
    doc["map"] = str(ROOT / "maps" / "lab-tee.yaml")
    return doc


def _special(kind: str, sandbox: Path) -> str:
    if kind == "FIFO":
        os.mkfifo(sandbox / "f")
        return str(sandbox / "f")
    if kind == "DIR":
        (sandbox / "d").mkdir()
        return str(sandbox / "d")
    if kind == "LINK_ZERO":
        (sandbox / "z").symlink_to("/dev/zero")
        return str(sandbox / "z")
    return kind


def draw(rng: random.Random, sandbox: Path) -> tuple[str, list[str], dict]:
    """One hostile input: its class, the command line, and how to run it (stdout)."""
    cls = rng.choice(["markup", "sweep-name", "boolean", "special", "overlap", "empty-output", "stdout"])
    doc = _mission()
    mission = sandbox / "m.yaml"
    if cls == "markup":
        field = rng.choice(["name", "description"])
        doc[field] = "".join(rng.choice(TEXTS) for _ in range(rng.randint(1, 4)))
        mission.write_text(yaml.safe_dump(doc))
        command = rng.choice([["validate", str(mission)], ["plan", str(mission), "-o", "p.json"]])
        return cls, command, {}
    if cls == "sweep-name":
        sweep = sandbox / "s.yaml"
        sweep.write_text(yaml.safe_dump({"name": rng.choice(PATHS) + rng.choice(TEXTS), "mission": "lab-tee",
                                         "parameters": {"planner.margin": [rng.choice([True, 0.0, "x"])]},
                                         "systems": ["hybrid"], "trials": 1, "duration": 0.5}))
        return cls, ["sweep", str(sweep), "--json"], {}
    if cls == "boolean":
        where = rng.choice([("robots", 0, "start"), ("robots", 2, "radius"), ("channel", None, "noise_dbm"),
                            ("controller", None, "kappa"), ("simulation", None, "duration"),
                            ("flows", 0, "confidence")])
        node = doc.setdefault(where[0], {})
        if where[1] is not None:
            node = node[where[1]]
        node[where[2]] = [True, 1.0] if where[2] == "start" else rng.choice([True, False])
        mission.write_text(yaml.safe_dump(doc))
        return cls, ["validate", str(mission)], {}
    if cls == "special":
        bad = _special(rng.choice(SPECIAL), sandbox)
        return cls, rng.choice([["validate", bad], ["report", bad, "-o", "rep"], ["sweep", bad, "-o", "sw"],
                                ["simulate", "lab-tee", "--plan", bad, "-o", "run"],
                                ["deploy", "lab-tee", "--robot", "scout", "--radio", "/dev/null",
                                 "--motors", "/dev/null", "--key", bad, "-o", "d"]]), {}
    if cls == "overlap":
        mission.write_text(yaml.safe_dump(doc))
        return cls, rng.choice([["plan", str(mission), "-o", str(mission)],
                                ["show", str(mission), "-o", str(mission)],
                                ["plan", str(mission), "-o", "x.json", "--plot", "x.json"]]), {}
    if cls == "empty-output":
        return cls, rng.choice([["plan", "lab-tee", "-o", rng.choice(["", " ", "\t"])],
                                ["schema", "-o", ""], ["show", "lab-tee", "-o", ""]]), {}
    return cls, rng.choice([["schema"], ["validate", "lab-tee"], ["validate", "lab-tee", "--json"]]), {
        "stdout": rng.choice(["full", "closed", "broken"])}


def run_one(args: list[str], how: dict, sandbox: Path) -> tuple[int, str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    stdout: int | object = subprocess.PIPE
    closer = None
    if how.get("stdout") == "full":
        stdout = open("/dev/full", "w")  # noqa: SIM115
        closer = stdout
    elif how.get("stdout") == "broken":
        r, w = os.pipe()
        os.close(r)
        stdout = w
    if how.get("stdout") == "closed":
        cmd = ["sh", "-c", 'exec "$@" >&-', "sh", *COMMSNAV, *args]
    else:
        cmd = [*COMMSNAV, *args]
    try:
        res = subprocess.run(cmd, stdout=stdout, stderr=subprocess.PIPE, text=True, cwd=sandbox, env=env,
                             timeout=120)
    finally:
        if closer is not None:
            closer.close()
        if isinstance(stdout, int) and stdout != subprocess.PIPE:
            os.close(stdout)
    return res.returncode, res.stderr


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=60)
    parser.add_argument("--seed", type=int, default=2027)
    opts = parser.parse_args()
    rng = random.Random(opts.seed)
    failures, tally = [], {}
    outside = Path("/tmp/heldout-escape")
    for n in range(opts.count):
        with tempfile.TemporaryDirectory(prefix="heldout-") as tmp:
            sandbox = Path(tmp)
            cls, args, how = draw(rng, sandbox)
            code, err = run_one(args, how, sandbox)
            ok = code in (0, 2, 3, 141) and "Traceback" not in err and "internal error" not in err
            ok = ok and not outside.exists()
            tally.setdefault(cls, [0, 0])[0 if ok else 1] += 1
            if not ok:
                failures.append((n, cls, args, how, code, err.strip()[-300:]))
    for f in failures:
        print("FAIL", json.dumps(f[:5], default=str), f[5].replace("\n", " | "))
    print("class\tkept\tbroken")
    for cls, (kept, broken) in sorted(tally.items()):
        print(f"{cls}\t{kept}\t{broken}")
    print(f"total\t{sum(k for k, _ in tally.values())}\t{sum(b for _, b in tally.values())}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
