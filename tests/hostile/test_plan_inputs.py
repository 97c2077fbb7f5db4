"""Plans given to simulate --plan and deploy --plan (issue 13, class 1): exit 2 naming what differs."""

from __future__ import annotations

import json

import pytest

from hostile_kit import mission_data, refused, special_path, write_mission


def _use(run_cli, tmp_path, plan, *extra, mission="lab-tee", command="simulate"):
    args = ["--plan", plan, "--duration", "2", "-o", tmp_path / "out", *extra]
    if command == "deploy":
        args = ["--robot", "scout", "--dry-run", *args]
    return run_cli(command, mission, *args)


def _edited(tee_plan, tmp_path, edit):
    data = json.loads(tee_plan.read_text())
    edit(data)
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(data))
    return path


def _set(key, value):
    def edit(data):
        data[key] = value
    return edit


def test_the_plan_of_this_mission_is_accepted(run_cli, tmp_path, tee_plan):
    assert _use(run_cli, tmp_path, tee_plan).code == 0


def test_another_digest_is_refused_and_accepted_on_request(run_cli, tmp_path, tee_plan):
    other = write_mission(tmp_path / "other.yaml", description="same robots, another file")
    refused(_use(run_cli, tmp_path, tee_plan, mission=other), "digest", "--ignore-digest")
    assert _use(run_cli, tmp_path, tee_plan, "--ignore-digest", mission=other).code == 0


@pytest.mark.parametrize(("change", "words"), [
    (lambda d: d["robots"][2].update(start=[2.3, 1.6]), "robot 'scout' starts at"),
    (lambda d: d["robots"][1].update(radius=0.3), "robot 'relay': radius"),
    (lambda d: d["flows"][0].update(a_min=0.31), "flows[0]"),
    (lambda d: d["channel"].update(l0_dbm=-45.0), "channel.l0_dbm"),
    (lambda d: d["channel"].update(model="polynomial"), "channel model"),
])
def test_with_ignore_digest_every_field_that_matters_is_compared(run_cli, tmp_path, tee_plan, change, words):
    data = mission_data()
    change(data)
    other = write_mission(tmp_path / "other.yaml", data)
    refused(_use(run_cli, tmp_path, tee_plan, "--ignore-digest", mission=other), "does not fit", words)


def _move(w, i, xy):
    def edit(data):
        data["formations"][w][i] = xy
    return edit


def _huddle(data):
    """The relay stays at its start and the scout comes within 0.35 m of it (radii add to 0.46)."""
    for w in range(1, len(data["formations"])):
        data["formations"][w][1] = [2.3, 1.0]
        data["formations"][w][2] = [2.3, 1.35]


@pytest.mark.parametrize(("edit", "words"), [
    (_move(5, 2, [4.0, 4.5]), "not in free space"),  # into the wall beside the tee's stem
    (_move(5, 2, [500.0, 500.0]), "not in free space"),  # out of the map
    (_move(3, 2, [3.8, 1.8]), "leave free space"),  # a move through the partition at x = 3
    (_move(0, 0, [1.6, 1.5]), "static but moves"),
    (_huddle, "overlap"),
    (lambda d: d["alpha"][3][2][0].__setitem__(0, 5.0), "outside [0, 1]"),
    (lambda d: d["alpha"][3][2][0].__setitem__(0, -1.0), "outside [0, 1]"),
    (lambda d: d["alpha"][3][1][0].__setitem__(0, 0.7) or d["alpha"][3][1][2].__setitem__(0, 0.7),
     "summing to"),
    (lambda d: d["times"].__setitem__(-1, 1e308), "times must start at 0 and increase"),
    (lambda d: d["times"].__setitem__(3, d["times"][2]), "increase"),
])
def test_unsound_plans_arerefused(run_cli, tmp_path, tee_plan, edit, words):
    path = _edited(tee_plan, tmp_path, edit)
    refused(_use(run_cli, tmp_path, path), "edited.json", words)


def test_unsound_plans_are_refused_by_deploy_too(run_cli, tmp_path, tee_plan):
    path = _edited(tee_plan, tmp_path, _move(5, 2, [4.0, 4.5]))
    refused(_use(run_cli, tmp_path, path, command="deploy"), "not in free space")


def test_nan_in_a_plan_is_not_json(run_cli, tmp_path, tee_plan):
    text = tee_plan.read_text().replace('"times": [\n  0.0', '"times": [\n  NaN', 1)
    path = tmp_path / "nan.json"
    path.write_text(text.replace("0.0,", "NaN,", 1))
    refused(_use(run_cli, tmp_path, path), "nan.json", "not valid JSON")


@pytest.mark.parametrize("special", ["/dev/zero", "/dev/null", "FIFO", "DIR", "/proc/self/status"])
def test_plan_that_is_not_a_regular_file(run_cli, tmp_path, special):
    special = special_path(special, tmp_path)
    refused(_use(run_cli, tmp_path, special), str(special))


@pytest.mark.parametrize("edit", [
    _set("times", "soon"), _set("formations", None), _set("version", 2), _set("format", "x"),
    lambda d: d.pop("alpha"), lambda d: d["robots"].pop(),
])
def test_plans_of_the_wrong_shape(run_cli, tmp_path, tee_plan, edit):
    refused(_use(run_cli, tmp_path, _edited(tee_plan, tmp_path, edit)), "edited.json")
