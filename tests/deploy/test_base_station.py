"""The base station on a scripted radio and clock: dispatch, start, a robot that rejoins resumes
at the waypoint it last reported (never 0), stop."""

from __future__ import annotations

import numpy as np
import pytest

from commsnav.core.control.auth import Frame
from commsnav.deploy.base_station import BaseStation
from commsnav.deploy.plans import robot_plans
from commsnav.deploy.wire import HELLO, READY, RUNNING, START, STATUS, STOP, WAITING, Hello, Start, Status
from commsnav.drivers.radio_link import ControlFrame


class ScriptRadio:
    """A radio whose received frames are given by the test and whose sends are recorded."""

    index = 0
    max_payload = 100
    baud = 1e9

    def __init__(self) -> None:
        self.inbox: list[ControlFrame] = []
        self.sent: list[tuple[int, bytes, object]] = []

    def send(self, kind, body, to=None, *args, **kwargs):
        self.sent.append((kind, bytes(body), to))
        return 1

    def take(self):
        out, self.inbox = self.inbox, []
        return out

    def hear(self, kind: int, sender: int, body: bytes, t: float) -> None:
        self.inbox.append(ControlFrame(Frame(kind, sender, 0, body), -50.0, t))


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += seconds


@pytest.fixture(scope="module")
def tee():
    from commsnav.core.mission.loader import load_mission

    return load_mission("lab-tee")


def _base(tee):
    times = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    forms = np.repeat(tee.starts[None], len(times), axis=0)
    plans = robot_plans(times, forms)
    radio, clock = ScriptRadio(), Clock()
    ap = tee.ids.index("ap")
    radio.index = ap
    return BaseStation(tee, plans, radio, clock, ap), radio, clock


def _status(origin: int, oseq: int, waypoint: int, state: int) -> bytes:
    return Status(origin, oseq, 1.0, 0.0, 0.0, waypoint, state, None, (0.0,), (1.0, 1.0, 1.0)).encode()


def _starts(radio) -> list[Start]:
    return [Start.decode(body) for kind, body, _ in radio.sent if kind == START]


def test_a_rejoining_robot_resumes_at_the_waypoint_it_reported(tee):
    base, radio, clock = _base(tee)
    relay = tee.ids.index("relay")
    lk = base.links[relay]
    for other in base.links.values():  # every plan delivered
        other.acked = True
    base.t0 = clock.now()
    clock.t += 5.0
    base.on_frame(ControlFrame(Frame(STATUS, relay, 1, _status(relay, 1, 4, RUNNING)), None, 5.0), 5.0)
    assert lk.status.waypoint == 4 and not lk.needs_start
    # the relay restarted: it announces itself again with the plan it holds, not running
    base.on_frame(ControlFrame(Frame(HELLO, relay, 2, Hello(READY, lk.digest, 0).encode()), None, 6.0), 6.0)
    assert lk.needs_start and lk.acked
    radio.sent.clear()
    clock.t += 1.0
    base.on_round(6.0)
    starts = [s for s in _starts(radio) if s.target == relay]
    assert starts and all(s.waypoint == 4 for s in starts), starts
    assert starts[0].run_id == base.run_id


def test_a_robot_never_heard_from_is_started_at_waypoint_0(tee):
    base, radio, clock = _base(tee)
    relay = tee.ids.index("relay")
    for other in base.links.values():
        other.acked = True
    base.t0 = clock.now()
    clock.t += 2.0
    lk = base.links[relay]
    base.on_frame(ControlFrame(Frame(HELLO, relay, 1, Hello(WAITING, lk.digest, 0).encode()), None, 2.0), 2.0)
    radio.sent.clear()
    clock.t += 1.0
    base.on_round(3.0)
    starts = [s for s in _starts(radio) if s.target == relay]
    assert starts and starts[0].waypoint == 0


def test_a_running_robot_is_not_started_again(tee):
    base, radio, clock = _base(tee)
    relay = tee.ids.index("relay")
    for other in base.links.values():
        other.acked = True
    base.t0 = clock.now()
    clock.t += 2.0
    base.on_frame(ControlFrame(Frame(STATUS, relay, 1, _status(relay, 1, 2, RUNNING)), None, 2.0), 2.0)
    radio.sent.clear()
    clock.t += 1.0
    base.on_round(3.0)
    assert not [s for s in _starts(radio) if s.target == relay]


def test_a_stop_request_is_broadcast_once_in_the_next_round(tee):
    base, radio, clock = _base(tee)
    base.request_stop()
    base.on_round(1.0)
    stops = [kind for kind, _, _ in radio.sent if kind == STOP]
    assert stops and base.stop_sent_at is not None
    before = len(radio.sent)
    base.request_stop()  # a second press changes nothing
    assert base.stop_requested.is_set() and len(radio.sent) == before
