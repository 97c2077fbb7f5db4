"""The agent loop on emulated hardware: a localiser that goes silent holds the robot."""

import csv
import socket
import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from commsnav.core.mission.loader import load_mission
from commsnav.core.planner import plan_mission
from commsnav.deploy.agent import Agent
from commsnav.deploy.hardware import EmulatedTeam, open_hardware
from commsnav.deploy.plans import plan_of
from commsnav.drivers.base import Geometry
from commsnav.drivers.clock import MonotonicClock
from commsnav.drivers.localisation import send_pose


@pytest.fixture(scope="module")
def lab_tee():
    mission = load_mission("lab-tee")
    return mission, plan_mission(mission, seed=0)


def test_stale_pose_holds_the_robot_and_the_loop_keeps_talking(lab_tee, tmp_path):
    mission, plan = lab_tee
    clock = MonotonicClock()
    team = EmulatedTeam(mission, clock).start()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    start = np.r_[mission.starts[1] - [Geometry().offset, 0.0], 0.0]
    stop_sending = threading.Event()

    def localiser():  # sends the start pose for 0.6 s, then goes silent
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.6 and not stop_sending.is_set():
            send_pose(port, time.monotonic(), start)
            time.sleep(0.02)

    sender = threading.Thread(target=localiser, daemon=True)
    sender.start()
    hw = open_hardware(mission, "relay", replace(team.options("relay"), pose=f"udp:{port}"), clock, bytes(32))
    try:
        agent = Agent(mission, plan_of(plan, 1), "relay", hw.radio, hw.base, hw.pose, clock,
                      Geometry().offset,
                      tmp_path / "relay")
        status = agent.run(1.6)
        agent.finish(status)
        speeds_after = team.motors["relay"].speeds()
    finally:
        stop_sending.set()
        hw.close()
        team.stop()
    assert status == "finished"
    with (tmp_path / "relay" / "log.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    held = [r for r in rows if r["stalled"] == "1"]
    assert rows[0]["stalled"] == "0" and len(held) >= 5 and rows[-1]["stalled"] == "1"
    speeds = [float(r["speed"]) for r in held]  # slowed down at the wheels' 1 m/s^2, then still
    assert all(b <= a + 1e-9 for a, b in zip(speeds, speeds[1:], strict=False)) and speeds[-1] == 0.0
    assert agent.stats.held == len(held) and agent.stats.sent == len(rows)  # it kept broadcasting
    assert speeds_after == (0.0, 0.0)
