"""End to end: three onboard agents (ap, relay, sensing) on emulated XBees and RoboClaws.

Every agent runs the real drivers (digi-xbee, basicmicro) against emulated hardware on
pseudo-terminals; a kinematic world turns each emulated RoboClaw's wheel motion into the true
pose. The relay reads its pose by odometry, the sensing robot gets it over UDP from the world
(as from a localiser). The clock runs 2x faster than the wall clock for agents and hardware;
under a loaded machine rounds may be skipped (the agent counts them), so counts are loose.
"""

import csv
import json
import socket
import time

import numpy as np
import pytest

from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.team import flow_labels
from commsnav.core.planner import plan_mission
from commsnav.deploy.hardware import EmulatedTeam, TeamRun
from commsnav.drivers.base import Geometry
from commsnav.drivers.clock import ScaledClock
from commsnav.runlog.writer import columns

SECONDS = 12.0
SCALE = 2.0


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def team_run(tmp_path_factory):
    mission = load_mission("lab-tee")
    plan = plan_mission(mission, seed=0)
    out = tmp_path_factory.mktemp("deploy-team")
    clock = ScaledClock(SCALE)
    team = EmulatedTeam(mission, clock, loss=0.1, seed=1, udp_ports={"scout": free_port()}).start()
    run = TeamRun(mission, plan, team, clock, Geometry().offset, bytes(32))
    try:
        for rid in mission.ids:
            run.open(rid, out / rid)
        run.start(list(mission.ids), SECONDS)
        statuses = run.join(timeout=60)
        # the motors are stopped now: the pose sources' last word against the world's truth
        time.sleep(0.1)  # a fresh UDP pose from the world
        sensed = {rid: run.members[rid].hardware.pose.read() for rid in team.motors}
        truth = {rid: team.world.pose(rid) for rid in team.motors}
    finally:
        run.close()
        team.stop()
    return mission, plan, out, run, statuses, (sensed, truth)


def rows(path):
    with path.open() as fh:
        return list(csv.reader(fh))


def test_every_agent_finished_and_logged_the_documented_columns(team_run):
    mission, _, out, run, statuses, _ = team_run
    errors = {rid: m.error for rid, m in run.members.items() if m.error}
    assert statuses == {"ap": "finished", "relay": "finished", "scout": "finished"}, errors
    cols = columns(flow_labels(mission))
    for rid in mission.ids:
        log = rows(out / rid / "log.csv")
        assert log[0] == cols and all(len(r) == len(cols) for r in log)
        assert {r[1] for r in log[1:]} == {rid}
        assert 0.6 * 10 * SECONDS <= len(log) - 1 <= 10 * SECONDS + 2  # 10 Hz
        assert rows(out / rid / "routes.csv")[0] == ["t", "flow", "source", "target", "alpha"]
        assert rows(out / rid / "radio.csv")[0] == ["t", "robot", "heard", "rssi_dbm", "chunks", "late"]
        meta = json.loads((out / rid / "run.json").read_text())
        assert meta["status"] == "finished" and meta["mode"] == "deploy" and meta["robot"] == rid
        assert meta["dry_run"] and meta["deploy"]["rounds"] == len(log) - 1
    rate = cols.index("rate_scout_ap")
    assert all(r[rate] == "nan" for rid in ("relay", "scout") for r in rows(out / rid / "log.csv")[1:])
    ap_rates = [float(r[rate]) for r in rows(out / "ap" / "log.csv")[1:]]
    assert max(ap_rates) > 0.3 and all(0.0 <= v <= 1.0 + 1e-9 for v in ap_rates)


def test_messages_were_exchanged_and_routing_became_active(team_run):
    mission, _, out, run, _, _ = team_run
    for rid in mission.ids:
        meta = json.loads((out / rid / "run.json").read_text())
        heard = meta["deploy"]["heard_ratio"]
        assert all(0.75 <= v <= 1.0 for v in heard.values()), heard  # 10 % loss on the air
        assert meta["deploy"]["rssi_dbm_last"] == -40.0
        counters = meta["deploy"]["radio"]
        assert counters["impostors"] == counters["decode_errors"] == counters["rejected"] == 0
        assert counters["delivered"] >= meta["deploy"]["messages_heard"] > 100  # every message heard
    scout = run.members["scout"].agent.state.routing  # the source routes its flow
    assert np.abs(scout.alpha).sum() > 0.1 and scout.lam.sum() > 0  # its dual for the flow is active
    for rid in ("relay", "scout"):
        routing = run.members[rid].agent.state.routing
        assert np.isfinite(routing.nb_position[mission.index("ap")]).all()
        # routes.csv logs a robot's links in use; with the utility at the source only (issue 11) a
        # relay carries no more than the flow needs: in use for a while, not necessarily at the end
        assert len(rows(out / rid / "routes.csv")) > 10
    heard_lam = run.members["ap"].agent.state.routing.nb_lam  # the duals the ap heard
    assert heard_lam[mission.index("relay")].sum() > 0 and heard_lam[mission.index("scout")].sum() > 0


def planned(plan, i, t):
    """The plan's position of robot i at time t (linear between waypoints)."""
    times, f = plan.times_array(), plan.formations_array()[:, i]
    return np.array([np.interp(t, times, f[:, 0]), np.interp(t, times, f[:, 1])])


def test_robots_moved_towards_their_waypoints_and_odometry_matches_the_world(team_run):
    mission, plan, out, run, _, (sensed, truth) = team_run
    for rid in ("relay", "scout"):
        i = mission.index(rid)
        agent = run.members[rid].agent
        start, end = mission.starts[i], agent.last_point
        assert agent.state.curator.index >= 1, f"{rid} still at its first waypoint"
        behind = np.linalg.norm(end - planned(plan, i, agent.last_t))  # from the plan's timed position
        if rid == "relay":  # it follows the plan's timing
            assert behind < 0.5, behind
        else:  # the plan has the scout pass its relay in the corridor; the inner loop lags there
            assert np.linalg.norm(end - start) > 1.0
        # odometry (relay) and the UDP pose (scout) against the world's truth
        np.testing.assert_allclose(sensed[rid][:2], truth[rid][:2], atol=0.03)
        assert np.cos(sensed[rid][2] - truth[rid][2]) > np.cos(0.03)
        log = rows(out / rid / "log.csv")
        assert float(log[-1][3]) == pytest.approx(end[0], abs=1e-4)
    ap = run.members["ap"].agent
    np.testing.assert_allclose(ap.last_point, mission.starts[0], atol=1e-9)  # P is placed on the start
    for rid in mission.ids:
        first = rows(out / rid / "log.csv")[1]
        assert (float(first[3]), float(first[4])) == pytest.approx(tuple(mission.starts[mission.index(rid)]))


def test_the_link_estimator_is_fed_from_the_frames_received(team_run):
    """The one controller learns its link rates on the robot too, from the radio's messages."""
    mission, _, _, run, _, _ = team_run
    for rid in mission.ids:
        agent = run.members[rid].agent
        learning = agent.config.learning
        assert learning is not None  # lab-tee leaves controller.rates at its default, learnt
        links = agent.state.links
        for j, other in enumerate(mission.ids):
            if other == rid:
                continue
            heard, missed = links.heard[j], links.missed[j]
            assert heard + missed > 0.8 * learning.memory, (rid, other)  # a full memory of broadcasts
            assert missed > 0.0  # the air loses 10 % of the frames: the gaps were counted
            # the radio's own count of the same sequence numbers (its last 50, not forgotten)
            assert abs(heard / (heard + missed) - agent.radio.heard_ratio(j)) < 0.25, (rid, other)
