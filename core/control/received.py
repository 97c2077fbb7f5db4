"""What a robot knows about each control message it received, beyond the message itself.

The controller's step takes the messages; a link-rate estimator (reception ratios from the
sender's sequence numbers, RSSI) needs the record around each one. The onboard agent builds a
:class:`ReceivedMessage` for every message its radio completed and keeps the round's records
next to the inbox it hands to the step; the simulator (``core/sim/transport.py``) hands every
robot the same records, for neighbour messages and for the centralized system's reports and
commands alike.
"""

from __future__ import annotations

from dataclasses import dataclass

from commsnav.core.control.messages import ControlBody


@dataclass(frozen=True)
class ReceivedMessage:
    """One control message as it arrived.

    Attributes:
        message: the decoded message: a neighbour message (its ``sender`` is the robot index),
            a position report (from ``message.robot``) or a coordinator command (from the
            coordinator, for ``message.robot``).
        seq: the sender's u16 message sequence number (+1 per broadcast, wraps at 65536), from
            which gaps (lost broadcasts) are counted.
        rssi_dbm: received signal strength of the message's last payload, dBm, or None when the
            radio does not report it per packet (then the agent's last AT DB answer is used).
        t: the receiver's clock when the message was completed, s.
    """

    message: ControlBody
    seq: int
    rssi_dbm: float | None
    t: float
