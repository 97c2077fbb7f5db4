"""Numeric options from the issue's list (13, classes 2 and 4): finite, in range, exit 2."""

from __future__ import annotations

import pytest


@pytest.mark.parametrize(("args", "option"), [
    (["simulate", "lab-tee", "--duration", "inf"], "--duration"),
    (["simulate", "lab-tee", "--duration", "nan"], "--duration"),
    (["simulate", "lab-tee", "--seed", "-1"], "--seed"),
    (["simulate", "lab-tee", "--trials", "1000000000"], "--trials"),
    (["simulate", "lab-tee", "--workers", "1000"], "--workers"),
    (["plan", "lab-tee", "--time-limit", "inf"], "--time-limit"),
    (["plan", "lab-tee", "--time-limit", "nan"], "--time-limit"),
    (["plan", "lab-tee", "--seed", "-1"], "--seed"),
    (["deploy", "lab-tee", "--robot", "relay", "--dry-run", "--heading", "nan"], "--heading"),
    (["deploy", "lab-tee", "--robot", "relay", "--dry-run", "--heading", "inf"], "--heading"),
    (["deploy", "lab-tee", "--robot", "relay", "--dry-run", "--duration", "inf"], "--duration"),
    (["deploy", "lab-tee", "--robot", "relay", "--dry-run", "--loss", "nan"], "--loss"),
])
def test_non_finite_or_out_of_range_options(run_cli, tmp_path, args, option):
    res = run_cli(*args, "-o", tmp_path / "out")
    assert res.code == 2, (res.code, res.err)
    assert option in res.err and "Traceback" not in res.err and "internal error" not in res.err
    assert not (tmp_path / "out").exists()


def test_duration_over_the_step_limit(run_cli, tmp_path, tee_plan):
    from hostile_kit import mission_data, write_mission

    data = mission_data()
    data["simulation"] = {"dt": 0.001}
    mission = write_mission(tmp_path / "fine.yaml", data)
    res = run_cli("simulate", mission, "--plan", tee_plan, "--ignore-digest", "--duration", "86400",
                  "-o", tmp_path / "out")
    assert res.code == 2 and "motion steps" in res.err, res.err
