"""The delivered rate a flow's destination measures: distinct packets by the slot they were made in.

Every packet carries the start time of the source's slot it left the source in
(:attr:`~.wire.FlowPacket.sent_t`; a retry carries its own slot); the source sends at most one
packet per slot (one draw of its routing row per slot, :mod:`.traffic`).
:class:`DeliveredWindow` counts, for each flow, the distinct slots whose packet has arrived,
over the ``window_slots`` source slots that end ``lag`` slots before the destination's current
slot, and divides by the number of those slots: packets per slot, 1.0 a perfect link used all
the time, as the simulator's :class:`~commsnav.core.sim.network.SlidingRate` normalises it.

Why by the source's slot, not by the round a packet arrived in: the slots of a round are sent
in a burst at the end of the round (:mod:`.traffic`), and a packet's delay varies (the race
between the source's and the destination's rounds, XBee retries, relay queues), so a window of
W *arrival* slots could hold packets made in more than W source slots, and the measured rate
exceeded 1 (1.02 seen in tests/cli/test_deploy_team.py). Counted by the source's slot, a
window can never hold more than one packet per slot, a packet that arrives twice (an
acknowledgement lost, the packet sent again) is counted once, and the rate is at most 1 by
construction.

``lag`` is one controller round of slots: a packet made in a round's slots leaves at the end
of that round and reaches the destination's next round at the earliest, so the window ends
there (the slots of the round just sent are not yet measurable). A packet that arrives after
its slot left the window is not counted (it came too late to count as delivered in time).
"""

from __future__ import annotations

import numpy as np

from commsnav.core.arrays import FloatArray


class DeliveredWindow:
    """Distinct delivered packets per source slot over a sliding window (see the module docstring).

    Args:
        window_slots: W, the window's length in slots (>= 1).
        k: number of flows (>= 1).
        lag: slots between the destination's current slot and the window's end (>= 0).
    """

    def __init__(self, window_slots: int, k: int, lag: int) -> None:
        if window_slots < 1 or k < 1 or lag < 0:
            raise ValueError(f"need window_slots >= 1, k >= 1, lag >= 0; got {window_slots}, {k}, {lag}")
        self.window_slots, self.lag = int(window_slots), int(lag)
        self._got: list[set[int]] = [set() for _ in range(k)]  # source slots whose packet arrived
        self._now = 0  # the destination's current slot

    def span(self, now: int | None = None) -> tuple[int, int]:
        """The window's source slots ``[start, end)`` at slot ``now`` (default: the current one)."""
        end = max(0, (self._now if now is None else now) - self.lag)
        return max(0, end - self.window_slots), end

    def add(self, flow: int, slot: int) -> bool:
        """Record that flow ``flow``'s packet made in source slot ``slot`` arrived.

        Returns:
            False if that slot's packet was counted already (a duplicate) or the slot has left
            the window (too late); True if it counts now or will once the window reaches it.
        """
        start, _ = self.span()
        got = self._got[flow]
        if slot < start or slot in got:
            return False
        got.add(slot)
        return True

    def advance(self, now: int) -> None:
        """Move the window to the destination's slot ``now`` (forgetting slots that left it)."""
        self._now = max(self._now, int(now))
        start, _ = self.span()
        for got in self._got:
            old = [s for s in got if s < start]
            for s in old:
                got.discard(s)

    def counts(self) -> np.ndarray:
        """(K,) distinct packets in the window now."""
        start, end = self.span()
        return np.array([sum(1 for s in got if start <= s < end) for got in self._got], dtype=np.int64)

    def rate(self) -> FloatArray:
        """(K,) delivered packets per slot over the window (zeros before the window has a slot)."""
        start, end = self.span()
        if end <= start:
            return np.zeros(len(self._got), dtype=np.float64)
        return np.asarray(self.counts() / (end - start), dtype=np.float64)
