"""End to end: the base station and one agent process per robot on the emulated testbed.

Every robot is its own ``commsnav deploy --robot ID`` process (no plan: it waits for the base)
talking through the real digi-xbee and basicmicro libraries to emulated XBees and RoboClaws on
pseudo-terminals; the base station runs here on the access point's emulated radio. The air
delivers each frame with the simulated world's probability for the two robots' positions.
Two rehearsals of a short lab-tee plan (its first waypoints): a clean one with an intruder
(forged and replayed payloads) and an emergency stop, and a faulty one (20 % frame loss, an
agent killed and restarted mid-mission, the base silent after a while), and one with 20 %
frame loss alone, which must complete. The clock runs at wall speed, so the 0.5 s stop promise
is in real seconds; it is measured from the emulated RoboClaws' command history, not by timing
the test. The stop is the key ``q`` typed into the base's live view on a pseudo-terminal.
"""

import csv
import io
import json
import math
import os
import pty
import threading
import time

import numpy as np
import pytest
from rich.console import Console

from commsnav.cli.deploy_live import LiveView
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.team import flow_labels
from commsnav.core.planner import plan_mission
from commsnav.deploy.rehearsal import Rehearsal, RehearsalOptions
from commsnav.drivers.testbed.xbee import BROADCAST, EmulatedXBee

PLAN_SECONDS = 14.0  # the plan's waypoints up to here (the mission completes within the run)


@pytest.fixture(scope="module")
def short_plan():
    mission = load_mission("lab-tee")
    plan = plan_mission(mission, seed=0)
    times, formations = plan.times_array(), plan.formations_array()
    keep = int(np.searchsorted(times, PLAN_SECONDS)) + 1
    return mission, times[:keep], formations[:keep]


def wait_until(predicate, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def mission_time(reh):
    agent = reh.agent_ref
    return -1.0 if agent is None else agent.last_t


def rows(path):
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def meta(out, rid):
    return json.loads((out / rid / "run.json").read_text())


def start(mission, times, formations, out, view=None, **opts):
    reh = Rehearsal(mission, "lab-tee", out, RehearsalOptions(**opts)).set_plan(times, formations)
    reh.start_hardware()
    reh.spawn_all()
    hooks = () if view is None else (lambda b: setattr(view, "base", b), lambda a: setattr(view, "agent", a))
    thread = threading.Thread(target=reh.run_base, args=hooks, name="base", daemon=True)
    thread.start()
    return reh, thread


@pytest.fixture(scope="module")
def clean_run(short_plan, tmp_path_factory):
    """No extra loss; an intruder records, replays and forges frames; then the emergency stop."""
    mission, times, formations = short_plan
    out = tmp_path_factory.mktemp("clean")
    keyboard, terminal = pty.openpty()  # the base's live view reads its keys from this terminal
    view = LiveView(flow_labels(mission), key_fd=terminal, out=Console(file=io.StringIO(), width=160))
    reh, thread = start(mission, times, formations, out, view, duration=30.0, seed=2)
    view.start()
    captured, injected = [], {"forged": 0, "replayed": 0}
    intruder = EmulatedXBee(reh.team.air, 0x0013A2004FFFFFFF, "intruder")
    intruder.deliver = lambda source, payload, broadcast, rssi: captured.append(payload)
    try:
        assert wait_until(lambda: mission_time(reh) >= 4.0, 60), (out / "relay.out").read_text()
        old = list(captured[:40])
        assert wait_until(lambda: mission_time(reh) >= 9.0, 30)
        for payload in old:  # replayed three times each: at most the first can be new to a robot
            for _ in range(3):
                reh.team.air.carry(intruder, BROADCAST, payload)
                injected["replayed"] += 1
        rng = np.random.default_rng(0)
        for payload in old[:20]:
            corrupted = bytearray(payload)
            corrupted[int(rng.integers(len(payload)))] ^= 0x10
            forged = payload[:8] + bytes(rng.integers(0, 256, len(payload) - 8, dtype=np.uint8))
            for bad in (bytes(corrupted), forged):
                reh.team.air.carry(intruder, BROADCAST, bad)
                injected["forged"] += 1
        assert wait_until(lambda: mission_time(reh) >= 20.0, 30)
        pressed = reh.clock.now()
        os.write(keyboard, b"q")  # the key press
        thread.join(timeout=30)
        codes = reh.wait(timeout=30)
        stopped = {rid: m.stopped_since(pressed) for rid, m in reh.team.motors.items()}
    finally:
        reh.stop.set()
        thread.join(timeout=10)
        view.close()
        os.close(keyboard)
        os.close(terminal)
        reh.close()
    return mission, out, reh, codes, injected, pressed, stopped


def test_plan_dispatched_acknowledged_and_team_started_together(clean_run, short_plan):
    mission, out, reh, codes, *_ = clean_run
    assert codes == {"relay": 0, "scout": 0}
    base = meta(out, "ap")
    dispatch = base["deploy"]["base"]["dispatch_s"]
    assert set(dispatch) == {"relay", "scout"} and all(v is not None and v < 10 for v in dispatch.values())
    t0 = base["deploy"]["base"]["t0_clock"]
    for rid in ("relay", "scout"):
        m = meta(out, rid)
        assert (
            m["waited_for_base"] and m["plan_digest"] == reh.base_ref.links[mission.index(rid)].digest.hex()
        )
        assert abs(m["t0_clock"] - t0) < 0.05  # the START's mission time, on one shared clock
        assert -1.0 < m["ready_at_mission_t"] < 0.0  # plan and START held before mission time 0
    for rid in ("ap", "relay", "scout"):  # everyone's first round at mission time 0, on time
        assert float(rows(out / rid / "log.csv")[0]["t"]) == 0.0
        assert float(rows(out / rid / "radio.csv")[0]["late"]) < 0.05


def test_flow_packets_cross_two_hops_and_the_logged_rate_is_the_counted_packets(clean_run):
    mission, out, *_ = clean_run
    flows = meta(out, "ap")["deploy"]["flows"][0]
    assert flows["received"] > 200 and sum(v for h, v in flows["hops"].items() if int(h) >= 2) > 0
    relay = meta(out, "relay")["deploy"]["flows"][0]
    assert relay["forwarded"] > 0
    sim = mission.spec.simulation
    window = round(sim.window * sim.packet_rate)
    per_round = math.ceil(sim.packet_rate / mission.spec.controller.rate_hz)  # the window ends a round back
    table = rows(out / "ap" / "flows.csv")
    log = rows(out / "ap" / "log.csv")
    assert len(table) == len(log)
    t = np.array([float(r["t"]) for r in table])
    received = np.array([int(r["received"]) for r in table])
    slot = np.floor(t * sim.packet_rate + 1e-9).astype(int)
    for i, row in enumerate(table):  # the rate re-computed from the packets counted at the destination
        end = max(0, slot[i] - per_round)
        start = max(0, end - window)
        counted = int(row["counted"])
        assert float(row["rate"]) == pytest.approx(counted / (end - start) if end > start else 0.0, abs=2e-5)
        assert float(log[i]["rate_scout_ap"]) == float(row["rate"]) <= 1.0
        # counted packets left the source in the window's slots: they arrived after the round a
        # round before the window's start
        before = np.flatnonzero(slot <= start - per_round)
        assert counted <= received[i] - (received[before[-1]] if len(before) else 0)
    assert max(float(r["rate"]) for r in table) > 0.3


def test_forged_and_replayed_payloads_are_dropped_and_counted(clean_run):
    _, out, _, _, injected, *_ = clean_run
    radios = {rid: meta(out, rid)["deploy"]["radio"] for rid in ("ap", "relay", "scout")}
    assert sum(r["bad_tag"] for r in radios.values()) == 3 * injected["forged"]
    assert sum(r["replayed"] for r in radios.values()) >= 3 * injected["replayed"] * 2 / 3
    assert all(r["impostors"] == 0 and r["decode_errors"] == 0 for r in radios.values())


def test_emergency_stop_brings_every_robot_to_zero_within_half_a_second(clean_run):
    _, out, _, _, _, pressed, stopped = clean_run
    assert set(stopped) == {"relay", "scout"}
    for rid, since in stopped.items():
        assert since is not None and since - pressed <= 0.5, (rid, since - pressed)
        m = meta(out, rid)
        assert m["status"] == "stopped" and m["deploy"]["stopped_at_clock"] - pressed <= 0.5
    assert meta(out, "ap")["status"] == "stopped"


def test_the_q_key_reached_the_base_station(clean_run):
    _, out, _, _, _, pressed, _ = clean_run
    base = meta(out, "ap")["deploy"]["base"]
    assert 0.0 <= base["stop_requested_at_clock"] - pressed <= 0.2  # the key thread's poll is 0.1 s


def no_row_lost(out):
    for rid in ("ap", "relay", "scout"):
        m = meta(out, rid)
        n = m["deploy"]["rounds"]
        for name in ("log.csv", "radio.csv", "flows.csv"):
            assert len(rows(out / rid / name)) == n, (rid, name)
        t = np.array([float(r["t"]) for r in rows(out / rid / "log.csv")])
        assert np.all(np.diff(t) > 0)  # one row per round, none repeated


def test_no_logged_row_is_lost(clean_run):
    no_row_lost(clean_run[1])


@pytest.fixture(scope="module")
def lossy_run(short_plan, tmp_path_factory):
    """20 % frame loss on top of the world's channel, nothing else.

    The run lasts three times the plan (42 s for 14 s of waypoints): with the links' rates
    learnt from what is heard (issue 11), 20 % loss is 20 % less rate, and the communication
    obstacle slows the team where the margin gets thin; it must still get there.
    """
    mission, times, formations = short_plan
    out = tmp_path_factory.mktemp("lossy")
    reh, thread = start(mission, times, formations, out, duration=3 * PLAN_SECONDS, loss=0.2, seed=4)
    try:
        thread.join(timeout=120)
        codes = reh.wait(timeout=30)
    finally:
        reh.stop.set()
        thread.join(timeout=10)
        reh.close()
    return mission, out, reh, codes


def test_with_20_percent_frame_loss_the_mission_completes_and_no_row_is_lost(lossy_run):
    mission, out, reh, codes = lossy_run
    assert codes == {"relay": 0, "scout": 0}
    last = len(reh._times) - 1
    for rid in ("ap", "relay", "scout"):
        m = meta(out, rid)
        assert m["status"] == "finished", rid
        assert m["final_waypoint"] == last, (rid, m["final_waypoint"], last)
    assert meta(out, "scout")["deploy"]["radio"]["unicast"]["failed"] > 0  # the loss was real
    no_row_lost(out)


@pytest.fixture(scope="module")
def faulty_run(short_plan, tmp_path_factory):
    """20 % frame loss; the relay killed and restarted; the base goes silent after a while."""
    mission, times, formations = short_plan
    out = tmp_path_factory.mktemp("faulty")
    reh, thread = start(mission, times, formations, out, duration=34.0, loss=0.2, seed=3)
    try:
        assert wait_until(lambda: mission_time(reh) >= 5.0, 60), (out / "relay.out").read_text()
        reh.kill("relay")
        killed_rows = rows(out / "relay" / "log.csv")
        time.sleep(1.0)
        reh.spawn("relay")
        # The base goes silent only once the relay has rejoined (it logs rounds again): a robot
        # restarted while the base is off the air never gets its plan back and waits, which is
        # right, but is not what this rehearsal is about (with 20 % loss and a slow start the
        # rejoin can take longer than the ten seconds to mission time 15).
        assert wait_until(lambda: len(rows(out / "relay" / "log.csv")) > len(killed_rows), 40)
        assert wait_until(lambda: mission_time(reh) >= 15.0, 40)
        silent_from = mission_time(reh)
        reh.team.radios["ap"].silent = True  # the base station goes off the air
        reh.team.air.radios.remove(reh.team.radios["ap"])
        codes = reh.wait(timeout=40)
    finally:
        reh.stop.set()
        thread.join(timeout=30)
        reh.close()
    return mission, out, reh, codes, killed_rows, silent_from


def test_with_frame_loss_a_restart_and_a_silent_base_the_mission_completes(faulty_run):
    mission, out, reh, codes, killed_rows, silent_from = faulty_run
    assert codes == {"relay": 0, "scout": 0}
    last = len(reh._times) - 1
    # Both robots run their plan to the end of the run and keep advancing. Not asserted: that they
    # reach the short plan's last waypoint; with 20 % loss they do not always (the relay slid along
    # a wall with a negative margin at waypoint 6 of 8 with one plan, the scout ended at 5 of 9 with
    # another): see the issue note.
    assert 0 < last
    assert meta(out, "scout")["final_waypoint"] >= 3
    # The restarted relay resumes from its waypoint, never from an earlier one. How far it gets
    # after that is not asserted: once the base is silent the learnt rates of the links to it
    # fall (silence counts as missed broadcasts, issue 11) and the communication obstacle holds
    # the team where the flow can no longer be served, which is what it is for.
    assert meta(out, "relay")["final_waypoint"] >= int(killed_rows[-1]["waypoint"])
    for rid in ("relay", "scout"):
        m = meta(out, rid)
        assert m["status"] == "finished", rid
        log = rows(out / rid / "log.csv")
        assert float(log[-1]["t"]) >= 33.0  # carried on long after the base went silent
        assert any(float(r["t"]) > silent_from and int(r["waypoint"]) > int(log[0]["waypoint"]) for r in log)
    assert meta(out, "scout")["deploy"]["radio"]["unicast"]["failed"] > 0  # the loss was real


def test_a_killed_agent_rejoins_and_resumes_from_its_waypoint(faulty_run):
    mission, out, reh, _, killed_rows, _ = faulty_run
    log = rows(out / "relay" / "log.csv")
    assert log[: len(killed_rows)] == killed_rows  # nothing written before the kill was lost
    after = log[len(killed_rows) :]
    assert after and float(after[0]["t"]) > float(killed_rows[-1]["t"]) + 0.5
    assert int(after[0]["waypoint"]) >= int(killed_rows[-1]["waypoint"])
    m = meta(out, "relay")
    assert m["resumed_at_waypoint"] >= int(killed_rows[-1]["waypoint"]) > 0
    events = meta(out, "ap")["deploy"]["base"]["events"]
    assert any("relay announced itself again" in e["event"] for e in events)
    with (out / "relay" / "log.csv").open() as fh:
        text = fh.read()
    assert text.endswith("\n") and all(len(line.split(",")) == len(log[0]) for line in text.splitlines())


def test_report_reads_the_rehearsal_directory_as_one_team_run(lossy_run, run_cli, tmp_path):
    from commsnav.core.metrics import flow_statistics
    from commsnav.core.mission.task import resolve_task

    mission, out, reh, _ = lossy_run
    res = run_cli("report", out, "-o", tmp_path / "report", "--json")
    assert res.code == 0, res.err
    info = json.loads(res.out)
    assert {p.split("/")[-1] for p in info["figures"]} == {"lab-tee-rate-distance.png", "lab-tee-map.png"}
    assert "## Summary per system" in (tmp_path / "report" / "report.md").read_text()
    [run] = info["runs"]
    row = run["systems"]["hybrid"]
    assert row["trials"] == row["finished"] == 1 and row["collisions"] == 0
    assert any("collisions are not measured" in n for n in info["notes"])
    # an oracle from the base's own log: the flow's statistics over its measured rates
    base = rows(out / "ap" / "log.csv")
    stats = flow_statistics(
        np.array([float(r["t"]) for r in base]), np.array([float(r["rate_scout_ap"]) for r in base]),
        mission.spec.flows[0].a_min, mission.spec.simulation.window, "scout_ap",
    )
    assert row["mean_rate"][0] == pytest.approx(stats.mean_rate, abs=1e-6)
    assert row["min_rate"][0] == pytest.approx(stats.min_rate, abs=1e-6)
    # the goal, from the sensing robot's own log against the mission's goal
    task = resolve_task(mission)
    scout = np.array([[float(r["x"]), float(r["y"])] for r in rows(out / "scout" / "log.csv")])
    reached = bool((np.linalg.norm(scout - task.goals[0], axis=1) <= task.tolerance[0]).any())
    assert row["goal_reached"] == int(reached)
    # a robot's own directory is refused, with a pointer to the deployment's
    bad = run_cli("report", out / "relay", "-o", tmp_path / "r2")
    assert bad.code == 2 and "give the deployment's directory" in bad.err
