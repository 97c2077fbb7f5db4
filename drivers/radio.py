"""The radio link: XBee modules in API mode through digi-xbee, every payload authenticated.

:class:`XBeeRadio` opens the XBee on a serial port (after :func:`~.xbee_probe.probe`), and
carries *frames* (:mod:`commsnav.core.control.auth`: a kind, the sender's index and sequence
number, a body, a truncated HMAC): each round's NeighbourMessage broadcast (chunked by
:mod:`commsnav.core.control.codec`), and the deploy protocol's other frames (plan chunks,
start, stop, status, flow packets) as broadcasts or unicasts. A received payload whose tag is
wrong (forged, corrupted, another mission's) or whose sequence number was seen before (a
replay) is dropped and counted (:meth:`XBeeRadio.counters`).

Nothing in the loop waits for the radio: frames are written as API packets without waiting
for their answer; a unicast's transmit status (the XBee's own acknowledgement and retries) is
handed to the sender's callback when it arrives, and AT DB (RSSI) is sent as a plain frame
and its answer picked up by a packet callback (digi-xbee's synchronous requests can stall a
full timeout when the answer comes back before the waiting thread is parked).

Unicast addresses are learned from authenticated frames: the 64-bit source address of a
frame whose tag is right becomes the address of the robot index it names.

The link estimate: :class:`~commsnav.drivers.radio_link.ReceptionStats` counts, per
neighbour, the share of its last ``window`` broadcasts that arrived (from the message
sequence numbers). Each neighbour message comes out of :meth:`XBeeRadio.drain` as a
:class:`~commsnav.core.control.received.ReceivedMessage` with that sequence number and the
RSSI (per packet on 802.15.4, whose RX64 frames carry it; on DigiMesh the last AT DB answer).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from typing import Any

import serial
from digi.xbee.devices import DigiMeshDevice, Raw802Device, XBeeDevice
from digi.xbee.exception import XBeeException
from digi.xbee.models.address import XBee16BitAddress, XBee64BitAddress
from digi.xbee.models.protocol import XBeeProtocol
from digi.xbee.packets.aft import ApiFrameType
from digi.xbee.packets.common import ATCommPacket, ATCommResponsePacket, TransmitPacket
from digi.xbee.packets.raw import TX64Packet

from commsnav.core.control.auth import OVERHEAD, FrameOpener, FrameSealer
from commsnav.core.control.codec import (
    DEFAULT_MAX_PAYLOAD,
    CodecError,
    Reassembler,
    chunk_body,
    decode_message,
    encode_message,
    seq_delta,
)
from commsnav.core.control.messages import NeighbourMessage
from commsnav.core.control.received import ReceivedMessage
from commsnav.drivers.errors import HardwareError
from commsnav.drivers.radio_link import ControlFrame, ReceptionStats, StatusCallback
from commsnav.drivers.xbee_probe import DEFAULT_BAUD, probe, protocol_of

KIND_NEIGHBOUR = 1  # the body is a codec chunk; the other kinds belong to commsnav.deploy.wire
RECEIVE_TYPES = (ApiFrameType.RECEIVE_PACKET, ApiFrameType.RX_64)
STATUS_TYPES = (ApiFrameType.TRANSMIT_STATUS, ApiFrameType.TX_STATUS)
STATUS_TIMEOUT = 2.0  # seconds after which a unicast without a transmit status counts as failed
logging.getLogger("digi.xbee").addHandler(logging.NullHandler())  # the errors raised say what matters

class XBeeRadio:
    """An XBee radio in API mode carrying this robot's authenticated frames (module docstring).

    Args:
        port: serial port of the XBee, e.g. ``/dev/xbee0``.
        index: this robot's index (the sender field of its frames).
        n: team size; k: number of flows (messages of another shape are dropped).
        team: the mission's team tag (:func:`commsnav.core.control.codec.team_tag`).
        key: the mission key (``--key FILE``).
        baud: serial baud rate (the XBee's BD setting).
        timeout: seconds to wait for each answer of the radio while opening.
        max_payload: largest radio payload, bytes (lowered to the radio's NP if smaller).
        clock: time source for ages (default :func:`time.monotonic`).
        first_seq: first frame sequence number (default: the wall clock in ms, see auth).
    """

    def __init__(
        self,
        port: str,
        index: int,
        n: int,
        k: int,
        team: int,
        key: bytes,
        baud: int = DEFAULT_BAUD,
        timeout: float = 1.0,
        max_payload: int = DEFAULT_MAX_PAYLOAD,
        clock: Callable[[], float] = time.monotonic,
        first_seq: int | None = None,
    ) -> None:
        self.port, self.index, self.n, self.k, self.team = port, index, n, k, team
        self.baud, self.timeout, self.max_payload, self._clock = baud, timeout, max_payload, clock
        self.protocol: XBeeProtocol | None = None
        self.opener = FrameOpener(key, team)
        self.sealer = FrameSealer(
            key, team, index, int(time.time() * 1000) if first_seq is None else first_seq
        )
        self.reassembler = Reassembler(team)
        self.reception = ReceptionStats(n)
        self.sent = 0
        self.frames_sent: Counter[int] = Counter()
        self.unicast = {"sent": 0, "acked": 0, "failed": 0, "unaddressed": 0}
        self.decode_errors = 0
        self.impostors = 0  # authentic frames in this robot's name that it did not send (a twin radio)
        self.addresses: dict[int, XBee64BitAddress] = {}
        self._device: XBeeDevice | None = None
        self._inbox: deque[tuple[bytes, float | None, float]] = deque(maxlen=4096)
        self._control: deque[ControlFrame] = deque(maxlen=8192)
        self._pending: dict[int, tuple[float, StatusCallback | None]] = {}
        self._rssi: float | None = None
        self._seq = int.from_bytes(os.urandom(2), "little")
        self._lock = threading.Lock()
        self._frame_id = 0

    def open(self) -> XBeeRadio:
        """Probe the radio, then open it with digi-xbee.

        Raises:
            HardwareError: missing port, no answer, or digi-xbee could not open it.
        """
        values = probe(self.port, self.baud, self.timeout)
        self.protocol = protocol_of(values)
        cls: type[XBeeDevice] = {
            XBeeProtocol.DIGI_MESH: DigiMeshDevice,
            XBeeProtocol.RAW_802_15_4: Raw802Device,
        }.get(self.protocol, XBeeDevice)
        device = cls(self.port, self.baud, _sync_ops_timeout=self.timeout)
        try:
            device.open()
        except (XBeeException, serial.SerialException, OSError) as exc:
            _quiet_close(device)
            raise HardwareError("radio", self.port, f"digi-xbee could not open the XBee: {exc}") from None
        self._device = device
        payload = self._parameter("NP")
        if payload:
            self.max_payload = min(self.max_payload, int.from_bytes(payload, "big"))
        device.add_packet_received_callback(self._on_packet)
        return self

    @property
    def protocol_name(self) -> str:
        """The firmware's protocol as digi-xbee names it (``DigiMesh``, ``802.15.4``...)."""
        return "unknown" if self.protocol is None else str(self.protocol.description)

    @property
    def room(self) -> int:
        """Bytes of body a frame can carry."""
        return self.max_payload - OVERHEAD

    @property
    def device(self) -> XBeeDevice:
        """The open digi-xbee device.

        Raises:
            HardwareError: the radio is not open.
        """
        if self._device is None:
            raise HardwareError("radio", self.port, "not open")
        return self._device

    def broadcast(self, msg: NeighbourMessage) -> int:
        """Broadcast one neighbour message (in as many frames as it needs); returns the frame count.

        Raises:
            HardwareError: the radio stopped accepting frames (port gone).
        """
        with self._lock:
            self._seq = (self._seq + 1) & 0xFFFF
            chunks = chunk_body(encode_message(msg), msg.sender, self._seq, self.team, self.room)
        for chunk in chunks:
            self.send(KIND_NEIGHBOUR, chunk)
        self.sent += 1
        return len(chunks)

    def send(
        self, kind: int, body: bytes, dest: int | None = None, on_status: StatusCallback | None = None
    ) -> bool:
        """Seal and send one frame: broadcast when ``dest`` is None, else unicast to robot ``dest``.

        A unicast is acknowledged by the receiving XBee (with the radio's own retries);
        ``on_status(delivered)`` is called from the radio's thread when the transmit status
        arrives (or with False after :data:`STATUS_TIMEOUT` without one).

        Returns:
            False when ``dest``'s address is not known yet (nothing is sent).

        Raises:
            HardwareError: the radio stopped accepting frames (port gone).
        """
        device = self.device
        broadcast = dest is None
        address = XBee64BitAddress.BROADCAST_ADDRESS if broadcast else self.addresses.get(dest)
        if address is None:
            self.unicast["unaddressed"] += 1
            return False
        with self._lock:
            payload = self.sealer.seal(kind, body)
            frame_id = 0
            if not broadcast:
                frame_id = self._next_frame_id()
                self._pending[frame_id] = (self._clock(), on_status)
                self.unicast["sent"] += 1
            self.frames_sent[kind] += 1
        if isinstance(device, Raw802Device):
            packet: Any = TX64Packet(frame_id, address, 0, payload)
        else:
            packet = TransmitPacket(frame_id, address, XBee16BitAddress.UNKNOWN_ADDRESS, 0, 0, payload)
        try:
            device.send_packet(packet, sync=False)
        except (XBeeException, serial.SerialException, OSError) as exc:
            raise HardwareError("radio", self.port, f"sending failed: {exc}") from None
        self._expire_pending()
        return True

    def knows(self, robot: int) -> bool:
        """Whether robot ``robot``'s address was learned from one of its frames."""
        return robot in self.addresses

    def drain(self) -> list[ReceivedMessage]:
        """Every neighbour message completed since the last call, by sender, in sequence order.

        Each sender's newest comes last, so a controller that merges them in order keeps the
        newest state, and the link estimator counts each broadcast that arrived (keeping only
        the newest would count a sender's second message of a round as missed).
        """
        now = self._clock()
        heard: dict[int, list[ReceivedMessage]] = {}
        while self._inbox:
            chunk, rssi, _ = self._inbox.popleft()
            done = self.reassembler.push(chunk, now)
            if done is None:
                continue
            sender, seq, body = done
            if sender == self.index:
                self.impostors += 1
                continue
            if sender >= self.n:
                self.decode_errors += 1
                continue
            try:
                msg = decode_message(sender, body, self.n, self.k)
            except CodecError:
                self.decode_errors += 1
                continue
            self.reception.heard(sender, seq)
            heard.setdefault(sender, []).append(
                ReceivedMessage(msg, seq, self._rssi if rssi is None else rssi, now)
            )
        out: list[ReceivedMessage] = []
        for s in sorted(heard):
            first = heard[s][0].seq
            out.extend(sorted(heard[s], key=lambda r, first=first: seq_delta(r.seq, first)))
        return out

    def take(self) -> list[ControlFrame]:
        """The other frames received since the last call, in arrival order."""
        out: list[ControlFrame] = []
        while self._control:
            out.append(self._control.popleft())
        return out

    def rssi(self) -> float | None:
        """RSSI of the last packet received (AT DB), dBm, as last answered; asks again.

        Returns None until the radio has answered a DB query with a value (it has none before
        it received a packet). Never waits for the radio.
        """
        device = self.device
        try:
            with self._lock:
                frame_id = self._next_frame_id()
            device.send_packet(ATCommPacket(frame_id, "DB"), sync=False)
        except (XBeeException, serial.SerialException, OSError) as exc:
            raise HardwareError("radio", self.port, f"AT DB failed: {exc}") from None
        return self._rssi

    def heard_ratio(self, sender: int) -> float:
        """Share of the sender's recent broadcasts that arrived (:class:`ReceptionStats`)."""
        return self.reception.ratio(sender)

    def counters(self) -> dict[str, Any]:
        """Frames sent, payloads received, and what was dropped and why."""
        r = self.reassembler.stats
        a = self.opener.counters
        return {
            "sent": self.sent,
            "frames_sent": sum(self.frames_sent.values()),
            "payloads_received": a.accepted + a.malformed + a.bad_tag + a.replayed,
            "authenticated": a.accepted,
            "bad_tag": a.bad_tag,
            "replayed": a.replayed,
            "malformed": a.malformed,
            "chunks": r.chunks,
            "delivered": r.delivered,
            "rejected": r.rejected,
            "duplicates": r.duplicates,
            "stale": r.stale,
            "decode_errors": self.decode_errors,
            "impostors": self.impostors,
            "unicast": dict(self.unicast),
            "frames_by_kind": {str(k): v for k, v in sorted(self.frames_sent.items())},
        }

    def close(self) -> None:
        """Close the XBee (safe to call twice)."""
        if self._device is not None:
            _quiet_close(self._device)
            self._device = None

    def __enter__(self) -> XBeeRadio:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _next_frame_id(self) -> int:
        """A frame id 1..255 (caller holds the lock); skips ids still waiting for a status."""
        for _ in range(255):
            self._frame_id = self._frame_id % 255 + 1
            if self._frame_id not in self._pending:
                return self._frame_id
        return self._frame_id

    def _on_packet(self, packet: Any) -> None:
        kind = packet.get_frame_type()
        if kind in RECEIVE_TYPES:
            self._on_receive(packet, kind)
        elif kind in STATUS_TYPES:
            with self._lock:
                entry = self._pending.pop(packet.frame_id, None)
            if entry is not None:
                self._settle(entry[1], packet.transmit_status.code == 0)
        elif kind == ApiFrameType.AT_COMMAND_RESPONSE and isinstance(packet, ATCommResponsePacket):
            value = packet.command_value
            if packet.command.upper() == "DB" and packet.real_status == 0 and value:
                self._rssi = -float(value[0])

    def _on_receive(self, packet: Any, kind: ApiFrameType) -> None:
        rssi = -float(packet.rssi) if kind == ApiFrameType.RX_64 else None
        verdict, frame = self.opener.check(bytes(packet.rf_data), self.index, self.sealer.seq)
        if verdict != "ok" or frame is None:
            return
        if frame.sender == self.index:
            self.impostors += 1
            return
        if frame.sender < self.n:
            self.addresses[frame.sender] = packet.x64bit_source_addr
        now = self._clock()
        if frame.kind == KIND_NEIGHBOUR:
            self._inbox.append((frame.body, rssi, now))
        else:
            self._control.append(ControlFrame(frame, rssi, now))

    def _settle(self, callback: StatusCallback | None, delivered: bool) -> None:
        self.unicast["acked" if delivered else "failed"] += 1
        if callback is not None:
            callback(delivered)

    def _expire_pending(self) -> None:
        now = self._clock()
        with self._lock:
            old = [fid for fid, (t, _) in self._pending.items() if now - t > STATUS_TIMEOUT]
            entries = [self._pending.pop(fid) for fid in old]
        for _, callback in entries:
            self._settle(callback, False)

    def _parameter(self, name: str) -> bytes | None:
        try:
            value = self.device.get_parameter(name, apply=False)
        except (XBeeException, serial.SerialException, OSError):
            return None
        return bytes(value) if value else None


def _quiet_close(device: XBeeDevice) -> None:
    try:
        device.close()
    except (XBeeException, serial.SerialException, OSError):
        pass
