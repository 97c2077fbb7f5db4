"""Where commands write (issue 13, classes 2, 4 and 6): whole files, only where asked, exit 2."""

from __future__ import annotations

import csv
import json
import os
import stat

import pytest

from commsnav.core import safeio
from hostile_kit import in_namespace, needs_unshare, refused, stuck_mission


def _tree(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize("command", [["plan", "lab-tee"], ["show", "lab-tee"], ["schema"]])
def test_output_that_is_a_directory(run_cli, tmp_path, command):
    (tmp_path / "out").mkdir()
    before = _tree(tmp_path)
    refused(run_cli(*command, "-o", tmp_path / "out"), "is a directory")
    assert _tree(tmp_path) == before  # show used to write out.png beside it


@pytest.mark.parametrize("command", [["plan", "lab-tee"], ["show", "lab-tee"], ["schema"]])
def test_output_under_a_regular_file(run_cli, tmp_path, command):
    (tmp_path / "file").write_text("x")
    refused(run_cli(*command, "-o", tmp_path / "file" / "out"), "is not a directory")


@pytest.mark.parametrize("target", ["/dev/full", "/dev/null", "/proc/self/plan.json", "/sys/plan.json"])
def test_output_in_kernel_pseudo_file_systems(run_cli, target):
    refused(run_cli("plan", "lab-tee", "-o", target), target)


def test_show_writes_exactly_the_name_given(run_cli, tmp_path):
    res = run_cli("show", "lab-tee", "-o", tmp_path / "drawing")
    assert res.code == 0, res.err
    assert _tree(tmp_path) == ["drawing"]
    assert (tmp_path / "drawing").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_run_directory_is_never_mixed_or_appended_to(run_cli, tmp_path, tee_plan):
    out = tmp_path / "run"
    args = ["simulate", "lab-tee", "--plan", tee_plan, "--duration", "2", "-o", out, "--json"]
    assert run_cli(*args, "--trials", "2").code == 0
    refused(run_cli(*args), "holds a run already", "--overwrite")
    assert run_cli(*args, "--overwrite").code == 0
    trial = ["trial-00", "trial-00/log.csv", "trial-00/routes.csv", "trial-00/run.json"]
    assert _tree(out / "hybrid") == trial
    rows = list(csv.DictReader((out / "hybrid" / "trial-00" / "log.csv").open()))
    assert [r["t"] for r in rows].count("0.0") == 3  # one round at t = 0: nothing appended
    assert run_cli("report", out, "-o", tmp_path / "report").code == 0


def test_a_run_into_a_file(run_cli, tmp_path, tee_plan):
    (tmp_path / "file").write_text("x")
    refused(run_cli("simulate", "lab-tee", "--plan", tee_plan, "-o", tmp_path / "file"), "not a directory")


def test_a_rehearsal_refuses_a_directory_with_a_run(run_cli, tmp_path, tee_plan):
    args = ["deploy", "lab-tee", "--plan", tee_plan, "--dry-run", "--duration", "1", "--time-scale", "4",
            "-o", tmp_path / "d"]
    assert run_cli(*args).code == 0
    refused(run_cli(*args), "holds a run already")
    assert run_cli(*args, "--overwrite").code == 0


def _meta_edit(run_copy, edit):
    path = run_copy / "hybrid" / "trial-00" / "run.json"
    meta = json.loads(path.read_text())
    edit(meta)
    path.write_text(json.dumps(meta))
    return path


@pytest.mark.parametrize(("edit", "key"), [
    (lambda m: m.update(trial="x"), "trial"),
    (lambda m: m.update(window="abc"), "window"),
    (lambda m: m.update(window=-1), "window"),
    (lambda m: m.update(system=["hybrid"]), "system"),
    (lambda m: m.update(robots="ap"), "robots"),
    (lambda m: m["robots"][0].update(id="a,b"), "robots.0.id"),
    (lambda m: m.update(flows=[{"label": 3, "a_min": "x"}]), "flows.0"),
    (lambda m: m.update(task_robot=7), "task_robot"),
    (lambda m: m["outcome"].update(collisions="many"), "outcome.collisions"),
    (lambda m: m["outcome"].update(flows="none"), "outcome.flows"),
    (lambda m: m.update(final_formation=[[0, 0]]), "final_formation must have one [x, y] per robot"),
    (lambda m: m.update(final_alpha=[[[0.1]] * 3] * 2), "final_alpha must have shape"),  # found by fuzzing
    (lambda m: m["final_alpha"][0].__setitem__(1, [0.1, 0.2]), "final_alpha must have shape"),
    (lambda m: m.update(mission_file=["/dev/zero"]), "mission_file"),
])
def test_run_json_fields_of_the_wrong_type(run_cli, run_copy, tmp_path, edit, key):
    _meta_edit(run_copy, edit)
    refused(run_cli("report", run_copy, "-o", tmp_path / "report"), "run.json", key)


@pytest.mark.parametrize("special", ["/dev/zero", "fifo"])
def test_run_json_mission_file_pointing_at_a_device(run_cli, run_copy, tmp_path, special):
    if special == "fifo":
        os.mkfifo(tmp_path / "fifo")
        special = str(tmp_path / "fifo")
    _meta_edit(run_copy, lambda m: m.update(mission_file=special, mission="no-such-mission"))
    res = run_cli("report", run_copy, "-o", tmp_path / "report")
    assert res.code == 0, res.err
    flat = " ".join(res.err.split())
    assert "mission not loaded" in flat and "not a regular file" in flat, flat


@pytest.mark.parametrize("special", ["/dev/zero", "/dev/null", "fifo"])
def test_log_csv_that_is_a_device(run_cli, run_copy, tmp_path, special):
    log = run_copy / "hybrid" / "trial-00" / "log.csv"
    log.unlink()
    if special == "fifo":
        os.mkfifo(log)
    else:
        log.symlink_to(special)
    refused(run_cli("report", run_copy, "-o", tmp_path / "report"), "log.csv", "not a regular file")


def test_names_from_run_json_never_leave_the_report_directory(run_cli, run_copy, tmp_path):
    _meta_edit(run_copy, lambda m: m.update(system="../../../escaped", mission="../../x"))
    before = _tree(tmp_path)
    res = run_cli("report", run_copy, "-o", tmp_path / "report", "--animate", "--json")
    assert res.code == 0, res.err
    written = [p for p in _tree(tmp_path) if p not in before]
    assert written and all(p.startswith("report") for p in written), written
    assert all(p.count("/") == 1 for p in written if p != "report"), written


def test_safe_name():
    assert safeio.safe_name("../../etc/passwd") == "etc-passwd"
    assert safeio.safe_name("..") == "unnamed" and safeio.safe_name("") == "unnamed"
    assert safeio.safe_name("a\nb,c") == "a-b-c" and len(safeio.safe_name("x" * 500)) == 64


def test_crash_dump_is_private_and_follows_no_link(run_cli, tmp_path, monkeypatch):
    import tempfile

    from commsnav.cli import commands_mission

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    victim = tmp_path / "victim"
    victim.write_text("keep me")
    (tmp_path / f"commsnav-crash-{os.getpid()}.txt").symlink_to(victim)  # the old predictable name

    def bug(mission):
        raise RuntimeError("a planted bug")

    monkeypatch.setattr(commands_mission, "summary", bug)
    monkeypatch.delenv("COMMSNAV_DEBUG", raising=False)
    res = run_cli("validate", "lab-tee")
    assert res.code == 1 and "internal error: RuntimeError: a planted bug" in res.err
    assert victim.read_text() == "keep me"
    dumps = [p for p in tmp_path.glob("commsnav-crash-*.txt") if not p.is_symlink()]
    assert len(dumps) == 1 and "a planted bug" in dumps[0].read_text()
    assert stat.S_IMODE(dumps[0].stat().st_mode) == 0o600


def test_a_crashed_trial_is_failed_with_its_reason(run_cli, tmp_path, tee_plan, monkeypatch):
    from commsnav.runlog import trials

    def crash(*args, **kwargs):
        raise OverflowError("cannot convert float infinity to integer")

    monkeypatch.setattr(trials, "make_team", crash)
    out = tmp_path / "run"
    res = run_cli("simulate", "lab-tee", "--plan", tee_plan, "--duration", "2", "-o", out, "--json")
    assert res.code == 1 and "hybrid trial 0 failed: OverflowError" in res.err
    meta = json.loads((out / "hybrid" / "trial-00" / "run.json").read_text())
    assert meta["status"] == "failed" and meta["error"]["type"] == "OverflowError"
    assert "Traceback" in meta["error"]["traceback"] and meta["error"]["exit_code"] == 1


@needs_unshare
def test_a_full_disk_keeps_the_previous_plan_and_whole_rows(tmp_path, tee_plan):
    mission = stuck_mission(tmp_path / "stuck.yaml")
    script = f"""
set -e
mkdir -p full && mount -t tmpfs -o size=300k tmpfs full
$COMMSNAV plan lab-tee -o full/plan.json --json > /dev/null
cp full/plan.json before.json
dd if=/dev/zero of=full/fill bs=4k 2>/dev/null || true
set +e
$COMMSNAV plan lab-tee -o full/plan.json --json > /dev/null 2> plan.err; echo $? > plan.rc
cmp full/plan.json before.json && echo same > plan.same
ls -a full > plan.ls
rm full/fill; dd if=/dev/zero of=full/fill bs=1k count=200 2>/dev/null
$COMMSNAV simulate {mission} --plan {tee_plan} --ignore-digest --duration 100 -o full/run --json \
    > /dev/null 2> sim.err; echo $? > sim.rc
cp full/run/hybrid/trial-00/log.csv log.csv
"""
    done = in_namespace(script, tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "plan.rc").read_text().strip() == "2"
    assert "full/plan.json: cannot write: No space left on device" in (tmp_path / "plan.err").read_text()
    assert (tmp_path / "plan.same").exists()
    assert not [n for n in (tmp_path / "plan.ls").read_text().split() if n.endswith(".tmp")]
    assert (tmp_path / "sim.rc").read_text().strip() == "2"
    assert "No space left on device" in (tmp_path / "sim.err").read_text()
    text = (tmp_path / "log.csv").read_text()
    assert text.endswith("\n")
    rows = list(csv.reader(text.splitlines()))
    assert len(rows) > 10 and len({len(r) for r in rows}) == 1


@needs_unshare
def test_a_read_only_directory(tmp_path, tee_plan):
    script = f"""
mkdir -p ro && mount -t tmpfs -o ro,size=64k tmpfs ro
$COMMSNAV plan lab-tee -o ro/plan.json --json > /dev/null 2> plan.err; echo $? > plan.rc
$COMMSNAV simulate lab-tee --plan {tee_plan} --duration 2 -o ro/run > /dev/null 2> sim.err; echo $? > sim.rc
$COMMSNAV show lab-tee -o ro/m.png > /dev/null 2> show.err; echo $? > show.rc
"""
    assert in_namespace(script, tmp_path).returncode == 0
    for name in ("plan", "sim", "show"):
        assert (tmp_path / f"{name}.rc").read_text().strip() == "2", name
        err = (tmp_path / f"{name}.err").read_text()
        assert "Read-only file system" in err and "ro/" in err and "Traceback" not in err, err


@pytest.mark.parametrize(("column", "value"), [("x", "99999999999"), ("y", "-1e6"), ("waypoint", "1e300"),
                                               ("speed", "nan"), ("stalled", "7")])
def test_log_values_out_of_range(run_cli, run_copy, tmp_path, column, value):  # found by the fuzz harness
    log = run_copy / "hybrid" / "trial-00" / "log.csv"
    lines = log.read_text().splitlines(keepends=True)
    header = lines[0].strip().split(",")
    cells = lines[5].rstrip("\n").split(",")
    cells[header.index(column)] = value
    lines[5] = ",".join(cells) + "\n"
    log.write_text("".join(lines))
    refused(run_cli("report", run_copy, "-o", tmp_path / "report"), "log.csv:6", f"column '{column}'")


def test_overwrite_keeps_the_old_run_when_the_new_one_cannot_start(run_cli, tmp_path, tee_plan):
    out = tmp_path / "run"
    args = ["simulate", "lab-tee", "--duration", "2", "-o", out, "--json", "--overwrite"]
    assert run_cli(*args, "--plan", tee_plan).code == 0
    before = _tree(out)
    (tmp_path / "bad.json").write_text("{}")
    refused(run_cli(*args, "--plan", tmp_path / "bad.json"), "bad.json")
    assert _tree(out) == before
