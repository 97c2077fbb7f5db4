"""The radio link: XBee modules in API mode through digi-xbee, carrying NeighbourMessages.

:class:`XBeeRadio` opens the XBee on a serial port, broadcasts each round's message (chunked
by :mod:`commsnav.core.control.codec`) and collects what it hears into an inbox that the
agent drains once per round, without blocking. Opening first *probes* the port with raw API
frames (AT AP, HV, VR, answered within ``timeout``): digi-xbee's own ``open()`` falls back to
the ``+++`` command mode when AP gets no answer and only fails after several seconds, and the
probe also tells which protocol the firmware speaks (DigiMesh or 802.15.4, from HV/VR, the
way digi-xbee infers it), so the matching device class is used and broadcasts are sent
asynchronously (``send_data_async_64`` to the broadcast address; no wait for the transmit
status, which arrives and is discarded by digi-xbee's listener).

The link estimate: :class:`ReceptionStats` counts, per neighbour, the share of its last
``window`` broadcasts that arrived (from the sequence numbers), and :meth:`XBeeRadio.rssi`
gives AT DB, the RSSI of the last packet received, in dBm. Nothing in the loop waits for the
radio: AT DB is sent as a frame without waiting and its 0x88 answer is picked up by a packet
callback (digi-xbee's synchronous requests can stall a full timeout when the answer comes
back before the waiting thread is parked).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Protocol

import serial
from digi.xbee.devices import DigiMeshDevice, Raw802Device, XBeeDevice
from digi.xbee.exception import XBeeException
from digi.xbee.models.address import XBee64BitAddress
from digi.xbee.models.protocol import XBeeProtocol
from digi.xbee.packets.aft import ApiFrameType
from digi.xbee.packets.common import ATCommPacket, ATCommResponsePacket

from commsnav.core.control.codec import (
    DEFAULT_MAX_PAYLOAD,
    CodecError,
    Reassembler,
    decode_message,
    encode_chunks,
    seq_delta,
)
from commsnav.core.control.messages import NeighbourMessage
from commsnav.drivers.errors import HardwareError

DEFAULT_BAUD = 115200
AT_RESPONSE = 0x88
logging.getLogger("digi.xbee").addHandler(logging.NullHandler())  # the errors raised say what matters


class RadioLink(Protocol):
    """What the agent needs from a radio."""

    def broadcast(self, msg: NeighbourMessage) -> int:
        """Send a message to every neighbour; returns the number of radio payloads."""
        ...

    def drain(self) -> list[NeighbourMessage]:
        """Messages completed since the last call (newest per sender), without blocking."""
        ...

    def rssi(self) -> float | None:
        """RSSI of the last packet received, dBm, or None."""
        ...

    def heard_ratio(self, sender: int) -> float:
        """Share of the sender's recent broadcasts that arrived, in [0, 1]."""
        ...

    def counters(self) -> dict[str, int]:
        """Counts of what the link sent, received and dropped."""
        ...

    def close(self) -> None:
        """Release the radio."""
        ...


class ReceptionStats:
    """Per-sender share of broadcasts heard, from their sequence numbers.

    Args:
        n: team size.
        window: how many of each sender's latest sequence numbers count.
    """

    def __init__(self, n: int, window: int = 50) -> None:
        self.window = window
        self._newest: list[int | None] = [None] * n
        self._seen: list[set[int]] = [set() for _ in range(n)]
        self._span: list[int] = [0] * n

    def heard(self, sender: int, seq: int) -> None:
        """Record that ``sender``'s message ``seq`` arrived."""
        newest = self._newest[sender]
        if newest is None or seq_delta(seq, newest) < -self.window:
            self._newest[sender], self._seen[sender], self._span[sender] = seq, {seq}, 1
            return
        if seq_delta(seq, newest) > 0:
            self._span[sender] = min(self.window, self._span[sender] + seq_delta(seq, newest))
            self._newest[sender] = newest = seq
        seen = self._seen[sender] | {seq}
        self._seen[sender] = {s for s in seen if 0 <= seq_delta(newest, s) < self.window}

    def ratio(self, sender: int) -> float:
        """Share of the sender's recent broadcasts heard, in [0, 1]; 0 if never heard."""
        span = self._span[sender]
        return len(self._seen[sender]) / span if span else 0.0


def _read_at_response(port: serial.Serial, frame_id: int, deadline: float) -> tuple[int, bytes] | None:
    """Read frames until the AT response with ``frame_id`` (status, value) or the deadline."""
    buf = bytearray()
    while time.monotonic() < deadline:
        buf += port.read(max(1, port.in_waiting))
        while True:
            start = buf.find(0x7E)
            if start < 0:
                buf.clear()
                break
            del buf[:start]
            if len(buf) < 3:
                break
            size = int.from_bytes(buf[1:3], "big")
            if len(buf) < size + 4:
                break
            data, check = bytes(buf[3 : 3 + size]), buf[3 + size]
            del buf[: size + 4]
            if (sum(data) + check) & 0xFF == 0xFF and len(data) >= 5 and data[0] == AT_RESPONSE:
                if data[1] == frame_id:
                    return data[4], data[5:]
    return None


def probe(port: str, baud: int = DEFAULT_BAUD, timeout: float = 1.0) -> dict[str, bytes]:
    """Ask an XBee for AP, HV and VR in API frames, each within ``timeout`` seconds.

    Raises:
        HardwareError: the port is missing or busy, or the radio does not answer in API mode.
    """
    if not os.path.exists(port):
        raise HardwareError("radio", port, "no such port (is the XBee plugged in? see docs/deploy.md)")
    try:
        link = serial.Serial(port, baud, timeout=0.05, write_timeout=timeout)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise HardwareError("radio", port, f"cannot open the port: {exc}") from None
    values: dict[str, bytes] = {}
    with link:
        link.reset_input_buffer()
        for frame_id, command in enumerate(("AP", "HV", "VR"), start=1):
            try:
                link.write(ATCommPacket(frame_id, command).output())
            except serial.SerialException as exc:
                raise HardwareError("radio", port, f"cannot write to the port: {exc}") from None
            answer = _read_at_response(link, frame_id, time.monotonic() + timeout)
            if answer is None:
                raise HardwareError(
                    "radio", port,
                    f"no answer to AT {command} within {timeout:g} s: check power, the baud rate "
                    f"(--radio-baud, now {baud}) and that the XBee is in API mode 1 (AP=1)",
                )
            status, value = answer
            if status != 0:
                raise HardwareError("radio", port, f"AT {command} failed with status {status}")
            values[command] = value
    return values


def protocol_of(values: dict[str, bytes]) -> XBeeProtocol:
    """The protocol digi-xbee infers from the HV and VR answers."""
    hv = values.get("HV", b"")
    return XBeeProtocol.determine_protocol(hv[0] if hv else None, bytearray(values.get("VR", b"")))


class XBeeRadio:
    """An XBee radio in API mode carrying this robot's broadcasts (see the module docstring).

    Args:
        port: serial port of the XBee, e.g. ``/dev/xbee0``.
        index: this robot's index (the sender field of its messages).
        n: team size; k: number of flows (messages of another shape are dropped).
        team: the mission's team tag (:func:`commsnav.core.control.codec.team_tag`).
        baud: serial baud rate (the XBee's BD setting).
        timeout: seconds to wait for each answer of the radio.
        max_payload: largest radio payload, bytes (lowered to the radio's NP if smaller).
        clock: time source for the reassembly ages (default :func:`time.monotonic`).
    """

    def __init__(
        self, port: str, index: int, n: int, k: int, team: int, baud: int = DEFAULT_BAUD,
        timeout: float = 1.0, max_payload: int = DEFAULT_MAX_PAYLOAD,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.port, self.index, self.n, self.k, self.team = port, index, n, k, team
        self.baud, self.timeout, self.max_payload, self._clock = baud, timeout, max_payload, clock
        self.protocol: XBeeProtocol | None = None
        self.reassembler = Reassembler(team)
        self.reception = ReceptionStats(n)
        self.sent = 0
        self.decode_errors = 0
        self.impostors = 0  # messages claiming to come from this robot's own index
        self._device: XBeeDevice | None = None
        self._inbox: deque[bytes] = deque(maxlen=4096)
        self._rssi: float | None = None
        self._seq = int.from_bytes(os.urandom(2), "little")
        self._lock = threading.Lock()

    def open(self) -> XBeeRadio:
        """Probe the radio, then open it with digi-xbee.

        Raises:
            HardwareError: missing port, no answer, or digi-xbee could not open it.
        """
        values = probe(self.port, self.baud, self.timeout)
        self.protocol = protocol_of(values)
        cls: type[XBeeDevice] = {
            XBeeProtocol.DIGI_MESH: DigiMeshDevice, XBeeProtocol.RAW_802_15_4: Raw802Device,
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
        device.add_data_received_callback(self._on_data)
        device.add_packet_received_callback(self._on_packet)
        return self

    @property
    def protocol_name(self) -> str:
        """The firmware's protocol as digi-xbee names it (``DigiMesh``, ``802.15.4``...)."""
        return "unknown" if self.protocol is None else str(self.protocol.description)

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
        """Broadcast one message (in as many payloads as it needs); returns the payload count.

        Raises:
            HardwareError: the radio stopped accepting frames (port gone).
        """
        with self._lock:
            self._seq = (self._seq + 1) & 0xFFFF
            chunks = encode_chunks(msg, self._seq, self.team, self.max_payload)
        device = self.device
        for payload in chunks:
            try:
                if isinstance(device, DigiMeshDevice | Raw802Device):
                    device.send_data_async_64(XBee64BitAddress.BROADCAST_ADDRESS, payload)
                else:
                    device.send_data_broadcast(payload)
            except (XBeeException, serial.SerialException, OSError) as exc:
                raise HardwareError("radio", self.port, f"broadcast failed: {exc}") from None
        self.sent += 1
        return len(chunks)

    def drain(self) -> list[NeighbourMessage]:
        """Messages completed since the last call, the newest one per sender, sorted by sender."""
        now = self._clock()
        newest: dict[int, tuple[int, NeighbourMessage]] = {}
        while self._inbox:
            done = self.reassembler.push(self._inbox.popleft(), now)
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
            if sender not in newest or seq_delta(seq, newest[sender][0]) > 0:
                newest[sender] = (seq, msg)
        return [newest[s][1] for s in sorted(newest)]

    def rssi(self) -> float | None:
        """RSSI of the last packet received (AT DB), dBm, as last answered; asks again.

        Returns None until the radio has answered a DB query with a value (it has none before
        it received a packet). Never waits for the radio.
        """
        device = self.device
        try:
            device.send_packet(ATCommPacket(device.get_next_frame_id(), "DB"), sync=False)
        except (XBeeException, serial.SerialException, OSError) as exc:
            raise HardwareError("radio", self.port, f"AT DB failed: {exc}") from None
        return self._rssi

    def heard_ratio(self, sender: int) -> float:
        """Share of the sender's recent broadcasts that arrived (:class:`ReceptionStats`)."""
        return self.reception.ratio(sender)

    def counters(self) -> dict[str, int]:
        """Messages sent, payloads received, and what was dropped and why."""
        r = self.reassembler.stats
        return {
            "sent": self.sent, "payloads_received": r.chunks, "delivered": r.delivered,
            "rejected": r.rejected, "duplicates": r.duplicates, "stale": r.stale,
            "decode_errors": self.decode_errors, "impostors": self.impostors,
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

    def _on_data(self, message: Any) -> None:
        self._inbox.append(bytes(message.data))

    def _on_packet(self, packet: Any) -> None:
        if packet.get_frame_type() != ApiFrameType.AT_COMMAND_RESPONSE or not isinstance(
            packet, ATCommResponsePacket
        ):
            return
        value = packet.command_value
        if packet.command.upper() == "DB" and packet.real_status == 0 and value:
            self._rssi = -float(value[0])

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
