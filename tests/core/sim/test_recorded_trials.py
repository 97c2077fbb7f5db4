"""Seeded trials give the same logs as the code that recorded them (exact speed-ups stay exact).

tests/data/recorded_trials.npz holds, for levine-corner with a stored plan schedule (so a
change of the planner does not move it):

* ``team/<case>/...``: 40 rounds (4 s) of each system's team driven by ``helpers.drive_team``
  (a synthetic world: links succeed with 0.9, positions integrate the commands): the
  commands, routing, margins, waypoints and the broadcast duals of every round. This is the
  controller and the channel model alone; ``hybrid-robust`` and ``hybrid-model`` cover the
  robust obstacle (rate variances) and the model rates.
* ``sim/<system>/...``: 3 simulated seconds of ``simulate`` in the ideal world
  (``old_world``: the ideal network, free control), seed 0: the logged ticks.

Every comparison is exact (``np.array_equal``): a change meant to be exact must reproduce
the bits. To record the file again from the current code (only when a change of results is
intended, and said so in the commit):

    .venv/bin/python tests/core/sim/test_recorded_trials.py
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from commsnav.core.control.configs import WaypointSchedule  # noqa: E402
from commsnav.core.control.messages import (  # noqa: E402
    CoordinatorCommand,
    NeighbourMessage,
    Outgoing,
    PositionReport,
)
from commsnav.core.mission.loader import load_mission  # noqa: E402
from commsnav.core.mission.variants import old_world, with_load, with_section  # noqa: E402
from commsnav.core.sim.runner import simulate  # noqa: E402
from commsnav.core.sim.systems import make_team  # noqa: E402
from helpers import DATA, drive_team  # noqa: E402

FIXTURE = DATA / "recorded_trials.npz"
ROUNDS = 40
SIM_SECONDS = 3.0
TEAM_CASES = {
    "hybrid": ("hybrid", {}),
    "hybrid-robust": ("hybrid", {"obstacle_margin": "robust"}),
    "hybrid-model": ("hybrid", {"rates": "model"}),
    "distributed": ("distributed", {}),
    "centralized": ("centralized", {}),
}
SIM_SYSTEMS = ("hybrid", "centralized", "distributed")
BODIES = (NeighbourMessage, CoordinatorCommand, PositionReport)


def schedule() -> WaypointSchedule:
    data = np.load(FIXTURE)
    return WaypointSchedule(data["plan/times"], data["plan/formations"], data["plan/alphas"])


def team_log(case: str, wp: WaypointSchedule) -> dict[str, np.ndarray]:
    system, controller = TEAM_CASES[case]
    mission = load_mission("levine-corner")
    if controller:
        mission = with_section(mission, "controller", **controller)
    team = make_team(system, mission, wp)  # type: ignore[arg-type]
    outputs, _ = drive_team(team, mission.starts, ROUNDS)
    messages = [message_numbers(m) for o in outputs for m in o.outbox]
    return {
        "velocity": np.stack([o.velocity for o in outputs]),
        "alpha": np.stack([o.alpha for o in outputs]),
        "margins": np.stack([o.margins for o in outputs]),
        "waypoint": np.stack([o.waypoint for o in outputs]),
        "messages": np.concatenate(messages) if messages else np.zeros(0),
        "message_counts": np.array([len(o.outbox) for o in outputs]),
    }


def message_numbers(out: Outgoing) -> np.ndarray:
    """Sender, destination (-1: broadcast), body type and every number the body holds."""
    body = out.body
    numbers = [float(out.sender), -1.0 if out.destination is None else float(out.destination),
               float(BODIES.index(type(body)))]
    for f in dataclasses.fields(body):
        numbers.extend(np.asarray(getattr(body, f.name), dtype=np.float64).ravel().tolist())
    return np.array(numbers)


def sim_log(system: str, wp: WaypointSchedule) -> dict[str, np.ndarray]:
    # backlogged sources, as when the fixture was recorded (a stream's frame times are draws too)
    mission = with_load(old_world(load_mission("levine-corner")), "saturate")
    run = simulate(mission, make_team(system, mission, wp), np.random.default_rng(0), SIM_SECONDS)  # type: ignore[arg-type]
    ticks = list(run)
    return {
        "t": np.array([t.t for t in ticks]),
        "positions": np.stack([t.positions for t in ticks]),
        "speed": np.stack([t.speed for t in ticks]),
        "rates": np.stack([t.rates for t in ticks]),
        "margins": np.stack([t.margins for t in ticks]),
        "alpha": np.stack([t.alpha for t in ticks]),
        "waypoint": np.stack([t.waypoint for t in ticks]),
    }


@pytest.mark.parametrize("case", sorted(TEAM_CASES))
def test_a_team_driven_by_the_controller_gives_the_recorded_rounds(case):
    recorded = np.load(FIXTURE)
    got = team_log(case, schedule())
    for key, value in got.items():
        assert np.array_equal(value, recorded[f"team/{case}/{key}"]), f"{case}: {key} differs"


@pytest.mark.parametrize("system", SIM_SYSTEMS)
def test_a_seeded_simulation_gives_the_recorded_ticks(system):
    recorded = np.load(FIXTURE)
    got = sim_log(system, schedule())
    for key, value in got.items():
        assert np.array_equal(value, recorded[f"sim/{system}/{key}"]), f"{system}: {key} differs"


def record() -> None:
    """Write the fixture from the current code (the plan schedule is planned once, seed 0)."""
    from commsnav.core.planner import plan_mission

    if FIXTURE.exists():
        wp = schedule()
    else:
        wp = WaypointSchedule.from_plan(plan_mission(load_mission("levine-corner"), seed=0))
    arrays = {"plan/times": wp.times, "plan/formations": wp.formations, "plan/alphas": wp.alphas}
    for case in TEAM_CASES:
        arrays |= {f"team/{case}/{k}": v for k, v in team_log(case, wp).items()}
    for system in SIM_SYSTEMS:
        arrays |= {f"sim/{system}/{k}": v for k, v in sim_log(system, wp).items()}
    np.savez_compressed(FIXTURE, **arrays)  # type: ignore[arg-type]
    print(f"wrote {FIXTURE}")


if __name__ == "__main__":
    record()
