"""The real digi-xbee library and the XBeeRadio against emulated XBees on pseudo-terminals."""

import os
import pty
import time

import numpy as np
import pytest
from digi.xbee.devices import DigiMeshDevice, Raw802Device, XBeeDevice
from digi.xbee.models.address import XBee64BitAddress
from digi.xbee.models.protocol import XBeeProtocol

from commsnav.core.control.messages import NeighbourMessage
from commsnav.drivers.errors import HardwareError
from commsnav.drivers.radio import XBeeRadio, probe
from commsnav.drivers.radio_link import ReceptionStats
from commsnav.drivers.testbed.xbee import Air, EmulatedXBee, FrameParser, api_frame

# Digi's XBeeDM_Receive_Data example (os.mbed.com): a broadcast transmit request of "Hello XBee!"
DIGI_EXAMPLE = bytes.fromhex(
    "7E 00 19 10 01 00 00 00 00 00 00 FF FF FF FE 00 00 48 65 6C 6C 6F 20 58 42 65 65 21 5A"
)
SERIAL = 0x0013A20040A1B2C0
KEY = bytes(range(32))


@pytest.fixture
def air():
    radios = []

    def make(n=2, protocol="digimesh", **kw):
        a = Air(**kw)
        radios.extend(EmulatedXBee(a, SERIAL + i, f"r{i}", protocol).start() for i in range(n))
        return a, radios[-n:]

    yield make
    for r in radios:
        r.stop()


def wait_for(predicate, timeout=2.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


def test_frames_match_digis_documented_example():
    assert api_frame(DIGI_EXAMPLE[3:-1]) == DIGI_EXAMPLE
    parser = FrameParser()
    assert parser.feed(b"\x00junk" + DIGI_EXAMPLE[:10]) == []
    assert parser.feed(DIGI_EXAMPLE[10:] + DIGI_EXAMPLE[:-1] + b"\x00") == [DIGI_EXAMPLE[3:-1]]
    assert parser.bad == 1


@pytest.mark.parametrize(("protocol", "cls", "expected"), [
    ("digimesh", DigiMeshDevice, XBeeProtocol.DIGI_MESH),
    ("802.15.4", Raw802Device, XBeeProtocol.RAW_802_15_4),
])
def test_digi_xbee_opens_broadcasts_receives_and_reads_rssi(air, protocol, cls, expected):
    _, (ra, rb) = air(2, protocol)
    a = XBeeDevice(ra.port, 115200, _sync_ops_timeout=1)
    b = cls(rb.port, 115200, _sync_ops_timeout=1)
    try:
        a.open()  # the generic class infers the protocol from HV/VR
        b.open()  # the specific class refuses any other protocol
        assert a.get_protocol() == b.get_protocol() == expected
        assert str(a.get_64bit_addr()) == f"{SERIAL:016X}" and a.get_node_id() == "r0"
        queried = {"AP", "HV", "VR", "SH", "SL", "NI", "CE"} | ({"MY"} if protocol == "802.15.4" else set())
        assert queried <= set(ra.at_queries)
        got = []
        b.add_data_received_callback(lambda m: got.append(m))
        a.send_data_broadcast(b"hello, world")  # synchronous: waits for the transmit status
        assert wait_for(lambda: got)
        assert bytes(got[0].data) == b"hello, world" and got[0].is_broadcast
        assert str(got[0].remote_device.get_64bit_addr()) == f"{SERIAL:016X}"
        b.send_data_async_64(XBee64BitAddress.BROADCAST_ADDRESS, b"back")
        msg = a.read_data(timeout=2)
        assert bytes(msg.data) == b"back"
        assert b.get_parameter("DB") == bytearray([40])  # -40 dBm, the air's default
    finally:
        a.close()
        b.close()


def test_radio_carries_chunked_messages_between_three_robots(air):
    _, ems = air(3)
    radios = [XBeeRadio(e.port, i, n=8, k=3, team=0x4242, key=KEY, timeout=0.5).open()
              for i, e in enumerate(ems)]
    try:
        assert all(r.protocol == XBeeProtocol.DIGI_MESH for r in radios)
        msg = NeighbourMessage(0, 3.25, np.array([1.5, -2.0]), np.array([0.5, 0.25, 0.0]),
                               np.linspace(0, 1, 24).reshape(8, 3))
        assert radios[0].broadcast(msg) == 2  # a 126-byte body: two frames of <= 100 bytes (16 for the tag)
        for r in radios[1:]:
            heard = []
            assert wait_for(lambda r=r, heard=heard: bool(heard.extend(r.drain()) or heard))
            (rec,) = heard
            got = rec.message
            assert got.sender == 0 and got.t == 3.25 and rec.rssi_dbm is None  # DigiMesh: no RSSI per packet
            np.testing.assert_allclose(got.alpha, msg.alpha, rtol=1e-6)
            assert r.drain() == []  # drained
            assert r.heard_ratio(0) == 1.0
        assert radios[1].rssi() is None  # the first DB query is only sent...
        assert wait_for(lambda: radios[1].rssi() == -40.0)  # ...its answer arrives later
        assert radios[0].drain() == []  # a radio does not hear itself
    finally:
        for r in radios:
            r.close()


def test_lossy_air_and_reception_ratio(air):
    _, ems = air(2, loss=0.5, seed=3)
    tx, rx = (XBeeRadio(e.port, i, n=2, k=1, team=1, key=KEY, timeout=0.5).open() for i, e in enumerate(ems))
    try:
        for t in range(40):
            tx.broadcast(NeighbourMessage(0, t, np.zeros(2), np.zeros(1), np.zeros((2, 1))))
        assert wait_for(lambda: ems[1].received_payloads >= 10)
        time.sleep(0.2)
        heard = rx.drain()
        # every message that arrived is handed over once, in sequence order, the newest last
        assert 0.2 * 40 < len(heard) < 0.8 * 40 and ems[1].received_payloads < 40
        seqs = [r.seq for r in heard]
        assert seqs == sorted(set(seqs)) and heard[-1].message.t == max(r.message.t for r in heard)
        assert rx.drain() == []
    finally:
        tx.close()
        rx.close()


def test_reception_stats_window():
    stats = ReceptionStats(n=2, window=10)
    for seq in (65530, 65532, 65534, 0, 2):  # every other one, across the wrap
        stats.heard(1, seq)
    assert stats.ratio(1) == pytest.approx(5 / 9)
    assert stats.ratio(0) == 0.0


def test_missing_port_is_a_clear_error(tmp_path):
    with pytest.raises(HardwareError, match="no such port"):
        probe(str(tmp_path / "xbee0"))


def test_silent_radio_fails_fast():
    master, slave = pty.openpty()  # nothing answers behind it
    try:
        start = time.monotonic()
        with pytest.raises(HardwareError, match="no answer to AT AP within 0.3 s"):
            XBeeRadio(os.ttyname(slave), 0, 2, 1, 0, KEY, timeout=0.3).open()
        assert time.monotonic() - start < 1.5
    finally:
        os.close(master)
        os.close(slave)


def test_a_second_radio_with_the_same_id_is_reported(air):
    _, ems = air(2)
    a, b = (XBeeRadio(e.port, 1, n=3, k=1, team=9, key=KEY, timeout=0.5).open() for e in ems)
    try:
        b.broadcast(NeighbourMessage(1, 0.0, np.zeros(2), np.zeros(1), np.zeros((3, 1))))
        assert wait_for(lambda: a.drain() == [] and a.counters()["impostors"] == 1)
        assert b.counters()["sent"] == 1
    finally:
        a.close()
        b.close()
