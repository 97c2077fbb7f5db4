"""The command in a gap between two walls: a known defect of the single nearest-wall obstacle.

The physical obstacle of the navigation function (eq. 8) is built from the one nearest wall
segment (``core/control/configs.py``, ``core/maps.py: nearest_wall``). In a gap between two
walls the nearest wall changes on the gap's midline, and with it the obstacle's gradient: the
command jumps from pushing away from one wall at near top speed to pushing away from the other.
On lab-tee this is the 0.95 m gap between the corridor's south wall and the partition's tip,
on the sensing robot's way to waypoint 3 of the plan; with the wheels' acceleration limit and
the localiser's lag, the rehearsal's robot chatters across the midline for tens of seconds
(docs/testing.md, "The flaky rehearsal test").

Eq. 8 assumes smooth obstacle functions; a smooth field changes by little over a few
millimetres. The test is marked ``xfail(strict=True)``: it fails today, and a fix of the
obstacle model makes it pass, which ends the mark.
"""

from __future__ import annotations

import numpy as np
import pytest

from commsnav.core.control.configs import WaypointSchedule, controller_configs
from commsnav.core.control.navigation import velocity
from commsnav.core.mission.loader import load_mission

GOAL = np.array([3.714, 1.153])  # the sensing robot's waypoint beyond the partition (lab-tee plan, seed 0)
STEP = 0.002  # m between neighbouring points across the gap


def scout_config():
    mission = load_mission("lab-tee")
    n, k = len(mission.ids), len(mission.spec.flows)
    schedule = WaypointSchedule(np.zeros(1), mission.starts[None].copy(), np.zeros((1, n, n, k)))
    return controller_configs(mission, schedule)[mission.index("scout")]


def largest_change_across(cfg, x: float) -> tuple[float, float]:
    """Largest change of the command between neighbouring points on a vertical line in the gap."""
    ys = np.arange(0.80, 1.15, STEP)
    commands = np.array(
        [velocity(np.array([x, y]), GOAL, np.zeros((0, 2)), cfg.nav, (cfg.walls,), None) for y in ys]
    )
    jumps = np.linalg.norm(np.diff(commands, axis=0), axis=1)
    i = int(np.argmax(jumps))
    return float(jumps[i]), float(ys[i])


def test_the_line_crosses_free_space_between_the_two_walls():
    cfg = scout_config()
    for y in (0.80, 1.15):  # both ends within clearance + 0.4 m of a wall, neither breached
        d, _ = cfg.walls(np.array([2.7, y]))
        assert cfg.nav.clearance < d < cfg.nav.clearance + 0.4, (y, d)
    _, below = cfg.walls(np.array([2.7, 0.80]))
    _, above = cfg.walls(np.array([2.7, 1.15]))
    assert below[1] > 0.0 > above[1]  # pushed north at the bottom, south at the top: two walls


@pytest.mark.xfail(strict=True, reason="single nearest-wall obstacle: the command jumps on a gap's midline")
@pytest.mark.parametrize("x", [2.6, 2.7, 2.8])
def test_the_command_changes_little_over_two_millimetres_in_a_gap(x):
    cfg = scout_config()
    jump, at = largest_change_across(cfg, x)
    v_max = cfg.nav.v_max
    assert jump < 0.1 * v_max, f"command jumps by {jump:.3f} m/s between y={at:.3f} and {at + STEP:.3f}"


def test_away_from_the_partition_the_same_line_is_smooth():
    """The bound above holds where one wall is near (the corridor east of the partition)."""
    cfg = scout_config()
    jump, at = largest_change_across(cfg, 5.0)
    assert jump < 0.1 * cfg.nav.v_max, (jump, at)
