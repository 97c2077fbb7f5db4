"""Second hostile round: text from user data is printed as it is, paths made from it stay
where they belong, outputs never replace inputs, keys are read like every other file."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml

from hostile_kit import (
    SPECIAL_KINDS,
    in_namespace,
    mission_data,
    needs_unshare,
    refused,
    special_path,
    write_mission,
)

MARKUP = "[/bold] [red]x[/red] [link=file:///etc]y[/link] :smile: local:abc: \\[z]"


def _marked(tmp_path: Path) -> Path:
    data = mission_data()
    data["name"] = MARKUP
    data["description"] = "[/] " + MARKUP
    return write_mission(tmp_path / "marked.yaml", data)


@pytest.mark.parametrize("command", ["validate", "plan"])
def test_markup_and_emoji_codes_in_a_mission_are_printed_as_they_are(run_cli, tmp_path, command):
    mission = _marked(tmp_path)
    extra = ["-o", tmp_path / "plan.json"] if command == "plan" else []
    res = run_cli(command, mission, *extra)
    assert res.code == 0, res.err
    assert MARKUP in res.out  # the literal text, brackets and colons kept
    assert "😄" not in res.out


def test_an_error_message_with_markup_in_a_value_is_printed_whole(run_cli, tmp_path):
    data = mission_data()
    data["robots"][1]["id"] = "[/bold]"
    res = run_cli("validate", write_mission(tmp_path / "m.yaml", data))
    flat = refused(res)
    assert "[/bold]" in flat


def test_a_sweep_name_cannot_move_the_default_output(run_cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "work").mkdir()
    sweep = tmp_path / "work" / "s.yaml"
    sweep.write_text(yaml.safe_dump({
        "name": "../../elsewhere/x", "mission": "lab-tee", "parameters": {"flows.0.a_min": [True]},
        "systems": ["hybrid"], "trials": 1}))
    monkeypatch.chdir(tmp_path / "work")
    from commsnav.cli.common import default_output

    out = default_output("sweep-../../elsewhere/x", "sweep")
    assert out.parent == Path("runs") and "/" not in out.name and not out.name.startswith(".")
    res = run_cli("sweep", sweep)
    refused(res, "parameters.flows.0.a_min", "boolean")  # a boolean is no a_min either
    assert not (tmp_path / "elsewhere").exists()


@pytest.mark.parametrize("name", ["../x", "/abs/path", "..", ".", "a/../../b", "\x00", "-rf", "~root"])
def test_default_outputs_stay_one_component_inside_runs(name):
    from commsnav.cli.common import default_output

    out = default_output(name, "fallback")
    assert out.parent == Path("runs")
    assert out.name not in ("", ".", "..") and "/" not in out.name and not out.name.startswith(("-", "."))


@pytest.mark.parametrize("args", [
    ["plan", "lab-tee", "-o", ""], ["plan", "lab-tee", "--plot", " "], ["show", "lab-tee", "-o", ""],
    ["schema", "-o", ""], ["simulate", "lab-tee", "-o", ""], ["report", "RUN", "-o", ""],
    ["sweep", "corner-amin", "-o", ""], ["deploy", "--new-key", ""],
])
def test_an_empty_output_path_is_refused(run_cli, tmp_path, args, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = run_cli(*[tmp_path if a == "RUN" else a for a in args])
    assert res.code == 2 and "empty path" in res.err, (res.code, res.err)
    assert list(tmp_path.iterdir()) == []


def test_a_plan_or_picture_may_not_replace_its_mission(run_cli, tmp_path):
    mission = write_mission(tmp_path / "m.yaml")
    before = mission.read_bytes()
    refused(run_cli("plan", mission, "-o", mission), "-o is the mission file")
    refused(run_cli("plan", mission, "-o", tmp_path / "p.json", "--plot", mission), "--plot is the mission")
    refused(run_cli("show", mission, "-o", mission), "-o is the mission file")
    refused(run_cli("plan", mission, "-o", tmp_path / "x.png", "--plot", tmp_path / "x.png"), "same file")
    assert mission.read_bytes() == before


def test_overwrite_may_not_remove_the_plan_it_reads(run_cli, tmp_path, tee_plan):
    out = tmp_path / "run"
    res = run_cli("simulate", "lab-tee", "--plan", tee_plan, "--duration", "1", "-o", out, "--json")
    assert res.code == 0, res.err
    refused(run_cli("simulate", "lab-tee", "--plan", out / "plan.json", "--duration", "1", "-o", out,
                    "--overwrite"), "--overwrite would remove")
    assert (out / "plan.json").is_file()


def test_a_report_may_not_be_written_into_its_run(run_cli, run_copy):
    refused(run_cli("report", run_copy, "-o", run_copy), "-o is the run directory")
    assert not (run_copy / "report.md").exists()


@pytest.mark.parametrize("kind", SPECIAL_KINDS)
def test_a_special_file_as_the_key_is_refused(run_cli, tmp_path, kind):
    key = special_path(kind, tmp_path)
    res = run_cli("deploy", "lab-tee", "--robot", "relay", "--radio", "/dev/null", "--motors", "/dev/null",
                  "--key", key, "-o", tmp_path / "out")
    refused(res, "key file")


def test_an_oversized_key_is_refused_unread(run_cli, tmp_path):
    key = tmp_path / "big.key"
    with key.open("wb") as fh:
        fh.truncate(1 << 34)  # sparse: 16 GiB that are never read
    res = run_cli("deploy", "lab-tee", "--robot", "relay", "--radio", "/dev/null", "--motors", "/dev/null",
                  "--key", key, "-o", tmp_path / "out")
    refused(res, "too large")


def test_a_new_key_appears_whole_and_private(run_cli, tmp_path):
    key = tmp_path / "k"
    assert run_cli("deploy", "--new-key", key).code == 0
    assert len(key.read_text().strip()) == 64 and (os.stat(key).st_mode & 0o077) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k"]
    before = key.read_bytes()
    refused(run_cli("deploy", "--new-key", key), "already exists")
    assert key.read_bytes() == before


@needs_unshare
def test_a_new_key_on_a_full_disk_leaves_no_file(tmp_path):
    script = """
mkdir -p full && mount -t tmpfs -o size=64k tmpfs full
dd if=/dev/zero of=full/fill bs=4k 2>/dev/null || true
$COMMSNAV deploy --new-key full/mission.key > /dev/null 2> key.err; echo $? > key.rc
ls -a full > key.ls
"""
    done = in_namespace(script, tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "key.rc").read_text().strip() == "2", (tmp_path / "key.err").read_text()
    assert "No space left on device" in (tmp_path / "key.err").read_text()
    assert sorted((tmp_path / "key.ls").read_text().split()) == [".", "..", "fill"]


@pytest.mark.parametrize(("section", "path", "value"), [
    ("robots", (1, "radius"), True), ("robots", (1, "start"), [True, 1.0]), ("simulation", ("dt",), False),
    ("channel", ("l0_dbm",), True), ("flows", (0, "a_min"), True), ("planner", ("margin",), False),
])
def test_a_boolean_is_not_a_number(run_cli, tmp_path, section, path, value):
    data = mission_data()
    node = data.setdefault(section, {})
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    res = run_cli("validate", write_mission(tmp_path / "m.yaml", data))
    refused(res, path[-1], "expected a number, got a boolean")


def test_a_boolean_is_still_a_boolean(run_cli, tmp_path):
    data = mission_data()
    data["robots"][1]["static"] = True
    assert run_cli("validate", write_mission(tmp_path / "m.yaml", data), "--json").code in (0, 3)
