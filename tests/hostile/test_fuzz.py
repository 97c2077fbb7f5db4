"""The fuzz harness (issue 13): hostile missions, maps, plans, run directories and options.

Hypothesis mutates good inputs (types, NaN and infinities, huge and tiny numbers, missing and
extra keys, truncation, devices and FIFOs in paths, hostile names) and runs each through the
real CLI in-process. Every example must: exit 0, 2 or 3 (never 1, an internal error), print
no traceback, answer within :data:`SECONDS` seconds, and write nothing outside its output
directory. CI runs a fixed, derandomized set of examples; ``COMMSNAV_FUZZ_EXAMPLES=N`` runs
N random examples per target instead (see docs/testing.md, "Fuzzing").
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import time
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers import ROOT
from hostile_kit import MAP, SPECIAL_KINDS, mission_data, mutate, special_path

SECONDS = 30.0  # per example, from the command's start
EXAMPLES = int(os.environ.get("COMMSNAV_FUZZ_EXAMPLES", "0"))


def fuzz_settings(ci_examples: int):
    """A fixed set of ``ci_examples`` in CI; COMMSNAV_FUZZ_EXAMPLES random ones when set."""
    return settings(
        max_examples=EXAMPLES or ci_examples,
        derandomize=not EXAMPLES,
        database=None if not EXAMPLES else settings.default.database,
        deadline=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                               HealthCheck.data_too_large],
    )


class FuzzTimeout(BaseException):
    """An example ran past SECONDS (a BaseException, so no command can swallow it)."""


def _alarm(signum, frame):
    raise FuzzTimeout(f"no answer within {SECONDS} s")


# --- values -----------------------------------------------------------------------------

HOSTILE_NAMES = st.sampled_from([
    "../../escape", "/etc/passwd", "a,b", "a\nb", "a\tb", "", " ", ".", "..", "x" * 300, "\x00",
    "\x1b[31mred", "[bold]markup[/]", "{x}", "%s%n", "名前", "a/b", "-rf", "ap",
    "[/bold]", "[/]", ":smile:", "local:abc:", "[link=file:///etc]x[/link]", "~/x", "//x", "./-x",
])
NUMBERS = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e-300, 1e-9, 1e9, 1e300, 2**63,
                     -2**63]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-10**30, 10**30),
)
JUNK = st.one_of(
    st.none(), st.booleans(), NUMBERS, HOSTILE_NAMES, st.text(max_size=10),
    st.lists(NUMBERS, max_size=4), st.dictionaries(st.text(max_size=4), NUMBERS, max_size=3),
)
SPECIAL_PATHS = st.sampled_from(SPECIAL_KINDS)


@st.composite
def mutated(draw, base, max_changes=3):
    """A copy of a JSON-like document with a few values replaced, deleted, renamed or added."""
    return mutate(draw, base, JUNK, max_changes)


def _yaml_text(doc) -> str:
    try:
        return yaml.safe_dump(doc, allow_unicode=True, sort_keys=False)
    except yaml.YAMLError:
        return json.dumps(doc, default=str)


@st.composite
def text_damage(draw, text: str) -> str:
    """Truncation, a duplicated line, or raw bytes spliced in."""
    kind = draw(st.sampled_from(["none", "none", "truncate", "duplicate", "splice"]))
    if kind == "truncate" and text:
        return text[: draw(st.integers(0, len(text) - 1))]
    if kind == "duplicate" and "\n" in text:
        lines = text.splitlines(keepends=True)
        i = draw(st.integers(0, len(lines) - 1))
        return "".join(lines[: i + 1] + [lines[i]] + lines[i + 1:])
    if kind == "splice" and text:
        i = draw(st.integers(0, len(text)))
        junk = ["\x00", "\ufeff", "&a", "*a", "!!python/object:os.system", "[", "{", ": :", "\t"]
        return text[:i] + draw(st.sampled_from(junk)) + text[i:]
    return text


# --- the harness --------------------------------------------------------------------------

def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    out = {}
    for p in root.rglob("*"):
        try:
            info = p.lstat()
        except OSError:
            continue
        out[str(p.relative_to(root))] = (info.st_size, info.st_mtime_ns)
    return out


def run_hostile(run_cli, sandbox: Path, *args) -> None:
    """Run the CLI on hostile input and check every promise of the issue."""
    out = sandbox / "out"
    before = {k: v for k, v in _snapshot(sandbox).items() if not k.startswith("out")}
    cwd = os.getcwd()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, SECONDS)
    started = time.monotonic()
    try:
        os.chdir(sandbox)
        res = run_cli(*args)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        os.chdir(cwd)
    elapsed = time.monotonic() - started
    if os.environ.get("COMMSNAV_FUZZ_LOG"):  # a tally of what the examples did (docs/testing.md)
        with open(os.environ["COMMSNAV_FUZZ_LOG"], "a", encoding="utf-8") as tally:
            tally.write(f"{args[0]}\t{res.code}\t{elapsed:.2f}\t{res.err.strip().splitlines()[-1:]}\n")
    shown = f"commsnav {' '.join(map(str, args))}\nexit {res.code}\n{res.err[-3000:]}"
    assert res.code in (0, 2, 3), shown
    assert "Traceback" not in res.err + res.out and "internal error" not in res.err, shown
    assert elapsed < SECONDS, shown
    after = {k: v for k, v in _snapshot(sandbox).items() if not k.startswith("out")}
    assert after == before, f"written outside {out}: {sorted(set(after.items()) ^ set(before.items()))}"


@pytest.fixture
def sandboxes(tmp_path_factory):
    """A fresh directory for every example (a function's fixtures are shared by its examples)."""
    return lambda: tmp_path_factory.mktemp("fuzz")


MISSION = mission_data()


@fuzz_settings(100)
@given(doc=mutated(MISSION), data=st.data())
def test_fuzz_missions(run_cli, sandboxes, doc, data):
    sandbox = sandboxes()
    if isinstance(doc, dict) and data.draw(st.integers(0, 4)) == 0:
        doc["map"] = special_path(data.draw(SPECIAL_PATHS), sandbox)
    text = data.draw(text_damage(_yaml_text(doc)))
    path = sandbox / "mission.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    command = data.draw(st.sampled_from(["validate", "validate", "validate", "show"]))
    extra = ["-o", sandbox / "out" / "m.png"] if command == "show" else ["--json"]
    run_hostile(run_cli, sandbox, command, path, *extra)


GRID = yaml.safe_load(MAP.read_text())
GRID["image"] = str(ROOT / "maps" / "lab-tee.pgm")
PGM = (ROOT / "maps" / "lab-tee.pgm").read_bytes()


@st.composite
def pgm_bytes(draw) -> bytes:
    kind = draw(st.sampled_from(["same", "header", "truncate", "noise", "png-lie"]))
    if kind == "header":
        w = draw(st.sampled_from([0, 1, 300, 20000, 2**31, -5]))
        h = draw(st.sampled_from([0, 1, 200, 20000, 2**31]))
        maxval = draw(st.sampled_from([1, 255, 65535, 0, 70000]))
        return f"P5\n{w} {h}\n{maxval}\n".encode() + PGM[-draw(st.integers(0, 5000)):]
    if kind == "truncate":
        return PGM[: draw(st.integers(0, len(PGM)))]
    if kind == "noise":
        return draw(st.binary(max_size=2000))
    if kind == "png-lie":
        return b"\x89PNG\r\n\x1a\n" + draw(st.binary(max_size=200))
    return PGM


@fuzz_settings(60)
@given(grid=mutated(GRID, 2), image=pgm_bytes(), data=st.data())
def test_fuzz_grid_maps(run_cli, sandboxes, grid, image, data):
    sandbox = sandboxes()
    (sandbox / "map.pgm").write_bytes(image)
    if isinstance(grid, dict) and grid.get("image") == GRID["image"]:
        special = data.draw(st.integers(0, 3)) == 0
        grid["image"] = special_path(data.draw(SPECIAL_PATHS), sandbox) if special else "map.pgm"
    (sandbox / "map.yaml").write_text(data.draw(text_damage(_yaml_text(grid))))
    mission = dict(MISSION, map=str(sandbox / "map.yaml"))
    (sandbox / "mission.yaml").write_text(_yaml_text(mission))
    run_hostile(run_cli, sandbox, "validate", sandbox / "mission.yaml", "--json")


@pytest.fixture(scope="module")
def good_plan(tmp_path_factory):
    from hostile_kit import cli

    path = tmp_path_factory.mktemp("fuzz-plan") / "plan.json"
    assert cli("plan", "lab-tee", "-o", path, "--json") == 0
    return json.loads(path.read_text())


@st.composite
def plan_text(draw, plan):
    doc = draw(mutated(plan, 2))
    text = json.dumps(doc, allow_nan=True)  # NaN and Infinity tokens, which JSON has not
    return draw(text_damage(text))


@fuzz_settings(80)
@given(data=st.data())
def test_fuzz_plans(run_cli, sandboxes, good_plan, data):
    sandbox = sandboxes()
    path = sandbox / "plan.json"
    path.write_text(data.draw(plan_text(good_plan)))
    plan_arg = special_path(data.draw(SPECIAL_PATHS), sandbox) if data.draw(st.integers(0, 9)) == 0 else path
    command = data.draw(st.sampled_from(["simulate", "simulate", "simulate", "deploy"]))
    if command == "simulate":
        run_hostile(run_cli, sandbox, "simulate", "lab-tee", "--plan", plan_arg, "--duration", "1",
                    "-o", sandbox / "out", "--json")
    else:
        run_hostile(run_cli, sandbox, "deploy", "lab-tee", "--robot", "relay", "--plan", plan_arg,
                    "--dry-run", "--duration", "0.3", "--time-scale", "5", "-o", sandbox / "out")


@pytest.fixture(scope="module")
def good_run(tmp_path_factory, good_plan):
    from hostile_kit import cli

    root = tmp_path_factory.mktemp("fuzz-run")
    (root / "plan.json").write_text(json.dumps(good_plan))
    assert cli("simulate", "lab-tee", "--plan", root / "plan.json", "--duration", "3", "-o", root / "run",
               "--json") == 0
    return root / "run"


@st.composite
def csv_damage(draw, text: str) -> str:
    lines = text.splitlines(keepends=True)
    kind = draw(st.sampled_from(["cell", "drop", "header", "text"]))
    i = draw(st.integers(0, len(lines) - 1))
    if kind == "cell":
        cells = lines[i].rstrip("\n").split(",")
        cells[draw(st.integers(0, len(cells) - 1))] = draw(st.sampled_from(
            ["nan", "inf", "-inf", "1e308", "", "x", '"', "a,b", "1.2.3", "-1", "99999999999"]))
        lines[i] = ",".join(cells) + "\n"
    elif kind == "drop":
        del lines[i]
    elif kind == "header":
        lines[0] = draw(st.sampled_from(["", "t\n", lines[0].replace("robot", "robots")]))
    else:
        return draw(text_damage(text))
    return "".join(lines)


@fuzz_settings(40)
@given(data=st.data())
def test_fuzz_run_directories(run_cli, sandboxes, good_run, data):
    sandbox = sandboxes()
    run = sandbox / "run"
    shutil.copytree(good_run, run)
    trial = run / "hybrid" / "trial-00"
    target = data.draw(st.sampled_from(["run.json", "run.json", "log.csv", "routes.csv", "special"]))
    if target == "run.json":
        meta = json.loads((trial / "run.json").read_text())
        doc = data.draw(mutated(meta, 2))
        if data.draw(st.booleans()):
            doc[data.draw(st.sampled_from(["system", "mission", "mission_file"]))] = data.draw(
                st.one_of(HOSTILE_NAMES, SPECIAL_PATHS.map(lambda k: special_path(k, sandbox))))
        (trial / "run.json").write_text(data.draw(text_damage(json.dumps(doc, allow_nan=True))))
    elif target in ("log.csv", "routes.csv"):
        path = trial / target
        path.write_text(data.draw(csv_damage(path.read_text())))
    else:
        victim = trial / data.draw(st.sampled_from(["run.json", "log.csv", "routes.csv"]))
        victim.unlink()
        kind = data.draw(SPECIAL_PATHS)
        if kind == "FIFO":
            os.mkfifo(victim)
        elif kind not in ("MISSING", "x" * 5000):  # a link's target is at most PATH_MAX
            victim.symlink_to(special_path(kind, sandbox))
    animate = ["--animate"] if data.draw(st.integers(0, 4)) == 0 else []
    run_hostile(run_cli, sandbox, "report", run, "-o", sandbox / "out", "--json", *animate)


OPTION_VALUES = st.sampled_from(["nan", "inf", "-inf", "-1", "0", "1e308", "1e-9", "99999999999999999999",
                                 "x", "", "1", "0.5"])


@fuzz_settings(60)
@given(data=st.data())
def test_fuzz_options(run_cli, sandboxes, good_plan, data):
    sandbox = sandboxes()
    (sandbox / "plan.json").write_text(json.dumps(good_plan))
    plan = sandbox / "plan.json"
    value = data.draw(OPTION_VALUES)
    out = data.draw(st.sampled_from(["out/x", "SPECIAL", "FILE"]))
    if out == "SPECIAL":  # never a real directory outside the sandbox: the harness would write there
        out = special_path(data.draw(st.sampled_from(["/dev/full", "/dev/null", "/proc/self/environ",
                                                      "FIFO", "LINK_TO_ZERO"])), sandbox)
    elif out == "FILE":
        (sandbox / "out").mkdir(exist_ok=True)
        (sandbox / "out" / "file").write_text("x")
        out = "out/file/below"
    choice = data.draw(st.sampled_from([
        ["simulate", "lab-tee", "--plan", plan, "--duration", value, "-o", out],
        ["simulate", "lab-tee", "--plan", plan, "--duration", "1", "--seed", value, "-o", out],
        ["simulate", "lab-tee", "--plan", plan, "--duration", "1", "--trials", value, "-o", out],
        ["simulate", "lab-tee", "--plan", plan, "--duration", "1", "--workers", value, "-o", out],
        ["plan", "lab-tee", "--time-limit", value, "-o", out],
        ["plan", "lab-tee", "--seed", value, "--time-limit", "3", "-o", out],
        ["deploy", "lab-tee", "--robot", "relay", "--plan", plan, "--dry-run", "--duration", "0.3",
         "--time-scale", "5", "--heading", value, "-o", out],
        ["deploy", "lab-tee", "--robot", "relay", "--plan", plan, "--dry-run", "--duration", value,
         "--time-scale", "5", "-o", out],
        ["deploy", "lab-tee", "--robot", "relay", "--plan", plan, "--dry-run", "--duration", "0.3",
         "--loss", value, "--time-scale", "5", "-o", out],
        ["show", "lab-tee", "-o", out],
        ["schema", "-o", out],
    ]))
    run_hostile(run_cli, sandbox, *choice)


# --- second round: user text, booleans, special files as every file argument ---------------

MARKUP = st.sampled_from(["[/bold]", "[/]", "[red]x", ":smile:", "local:abc:", "[link=file:///]y", "\\[z]",
                          "[bold]x[/bold]", "a:b:c", "[[/]]"])
NUMERIC_FIELDS = [("robots", 1, "radius"), ("robots", 1, "max_speed"), ("flows", 0, "a_min"),
                  ("flows", 0, "confidence"), ("channel", None, "l0_dbm"), ("simulation", None, "dt"),
                  ("planner", None, "margin"), ("task", "goal", "tolerance")]


@fuzz_settings(20)
@given(data=st.data())
def test_fuzz_user_text_and_booleans(run_cli, sandboxes, data):
    """Markup in names is printed as it is; a boolean in a numeric field is exit 2."""
    sandbox = sandboxes()
    doc = json.loads(json.dumps(MISSION))
    text = "".join(data.draw(st.lists(st.one_of(MARKUP, st.text(max_size=3)), min_size=1, max_size=4)))
    text = "".join(c for c in text if c >= " " and c != "\x7f") or "[/]"
    doc["name"], doc["description"] = text, data.draw(MARKUP) + text
    boolean = data.draw(st.booleans())
    if boolean:
        section, index, key = data.draw(st.sampled_from(NUMERIC_FIELDS))
        node = doc.setdefault(section, {})
        if index == "goal":
            node = node["goals"][0]
        elif index is not None:
            node = node[index]
        node[key] = data.draw(st.booleans())
    path = sandbox / "mission.yaml"
    path.write_text(_yaml_text(doc), encoding="utf-8")
    res = run_cli("validate", path)
    assert "Traceback" not in res.err and "internal error" not in res.err, res.err
    if boolean:
        assert res.code == 2 and "got a boolean" in res.err, (res.code, res.err)
    else:
        assert res.code in (0, 3), res.err
        assert text in res.out, (text, res.out[:300])


@fuzz_settings(20)
@given(data=st.data())
def test_fuzz_special_files_as_every_file_argument(run_cli, sandboxes, good_plan, good_run, data):
    """A device, FIFO, directory, link to /dev/zero ... as any file a command reads: exit 2."""
    sandbox = sandboxes()
    (sandbox / "plan.json").write_text(json.dumps(good_plan))
    bad = special_path(data.draw(SPECIAL_PATHS), sandbox)
    key = sandbox / "mission.key"
    from commsnav.drivers.keyfile import new_key

    new_key(key)
    choice = data.draw(st.sampled_from([
        ["validate", bad], ["show", bad, "-o", "out/m.png"], ["plan", bad, "-o", "out/p.json"],
        ["simulate", "lab-tee", "--plan", bad, "--duration", "1", "-o", "out/run"],
        ["report", bad, "-o", "out/rep"], ["sweep", bad, "-o", "out/sw"],
        ["deploy", "lab-tee", "--robot", "relay", "--radio", "/dev/null", "--motors", "/dev/null",
         "--key", bad, "-o", "out/d"],
        ["deploy", "lab-tee", "--plan", bad, "--dry-run", "--duration", "0.3", "--time-scale", "5",
         "-o", "out/reh"],
    ]))
    run_hostile(run_cli, sandbox, *choice)
