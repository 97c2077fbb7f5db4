"""Opening an XBee: probing the port with raw API frames before digi-xbee opens it.

digi-xbee's own ``open()`` falls back to the ``+++`` command mode when AT AP gets no answer and
only fails after several seconds; :func:`probe` asks AP, HV and VR in API frames, each within
``timeout``, and :func:`protocol_of` tells the firmware's protocol (DigiMesh or 802.15.4) from
HV/VR the way digi-xbee infers it.
"""

from __future__ import annotations

import os
import time

import serial
from digi.xbee.models.protocol import XBeeProtocol
from digi.xbee.packets.common import ATCommPacket

from commsnav.drivers.errors import HardwareError

DEFAULT_BAUD = 115200
AT_RESPONSE = 0x88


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
