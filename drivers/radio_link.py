"""What a robot's agent needs from a radio, independent of the XBee.

:class:`RadioLink` is the interface the deploy agent, the base station and the flow traffic
program against (:class:`~commsnav.drivers.radio.XBeeRadio` is the real one, the tests'
emulated radios are others); :class:`ControlFrame` is a received frame that is not a neighbour
message; :class:`ReceptionStats` counts, per neighbour, the share of its recent broadcasts
that arrived, from their sequence numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from commsnav.core.control.auth import Frame
from commsnav.core.control.codec import seq_delta
from commsnav.core.control.messages import NeighbourMessage
from commsnav.core.control.received import ReceivedMessage

__all__ = ["ControlFrame", "RadioLink", "ReceptionStats", "StatusCallback"]

StatusCallback = Callable[[bool], None]


@dataclass(frozen=True)
class ControlFrame:
    """A received frame of a kind other than neighbour messages."""

    frame: Frame
    rssi_dbm: float | None
    t: float


class RadioLink(Protocol):
    """What the agent needs from a radio."""

    index: int
    max_payload: int

    def broadcast(self, msg: NeighbourMessage) -> int:
        """Send a message to every neighbour; returns the number of radio payloads."""
        ...

    def send(
        self, kind: int, body: bytes, dest: int | None = None, on_status: StatusCallback | None = None
    ) -> bool:
        """Send one frame, broadcast (``dest`` None) or to a robot; False if its address is unknown."""
        ...

    def drain(self) -> list[ReceivedMessage]:
        """Neighbour messages completed since the last call (each sender's newest last), without blocking."""
        ...

    def take(self) -> list[ControlFrame]:
        """Other frames received since the last call, in arrival order."""
        ...

    def knows(self, robot: int) -> bool:
        """Whether a unicast to ``robot`` can be addressed (it was heard)."""
        ...

    def rssi(self) -> float | None:
        """RSSI of the last packet received, dBm, or None."""
        ...

    def heard_ratio(self, sender: int) -> float:
        """Share of the sender's recent broadcasts that arrived, in [0, 1]."""
        ...

    def counters(self) -> dict[str, Any]:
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
