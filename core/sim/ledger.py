"""The flows of a packet network: their sources (backlogged, or streams of a stated load) and their ledger.

Shared by the ideal :class:`~.network.PacketNetwork` and the shared medium
(:class:`~.medium.SharedMedium`). A stream's source offers one frame per frame interval at a
uniform time within it (periodic with jitter: a video encoder emits one picture per interval,
and the radio's serial link moves it within that interval; a Poisson source would add bursts a
constant-rate encoder does not make) into a source queue that holds as many frames as a relay
queue; what does not fit is dropped at the source and counted (docs/run-format.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from commsnav.core.arrays import BoolArray, IntArray


class FlowLedger:
    """The flows of a packet network, their sources and what became of their packets.

    Shared by the networks (the ideal :class:`PacketNetwork` and the shared medium).
    Subclasses keep ``_queue`` (N, K), ``_generated`` (K,), ``_delivered`` (K,), ``_dropped``
    and ``_lost`` (N, K) as lists or arrays of ints, and count ``_slots``. Every source is
    backlogged until :meth:`set_sources` gives some of them a load; then, per call of their
    ``advance``, :meth:`_stream_arrivals` draws the frames the streams offer in its slots and
    :meth:`_admit` puts one slot's frames into the source queues. ``_backlogged`` (N, K) says
    which (node, flow) always holds a packet: a stream's source is not, it sends what it holds.

    Attributes:
        n: number of nodes.
        flows: (source, destination) node indices of every flow.
        queue_cap: capacity of each relay queue and of each stream's source queue, packets
            per (node, flow).
    """

    _queue: list[list[int]] | IntArray
    _generated: list[int] | IntArray
    _delivered: list[int] | IntArray
    _dropped: list[list[int]] | IntArray
    _lost: list[list[int]] | IntArray
    _slots: int

    def __init__(self, n: int, flows: Sequence[tuple[int, int]], queue_cap: int) -> None:
        """Check and keep the team size, the flows and the queue capacity.

        Raises:
            ValueError: on bad sizes, indices or a flow whose source is its destination.
        """
        if n < 1 or queue_cap < 1 or len(flows) < 1:
            raise ValueError(f"need n >= 1, queue_cap >= 1 and a flow, got {n}, {queue_cap}, {flows}")
        for s, d in flows:
            if not (0 <= s < n and 0 <= d < n) or s == d:
                raise ValueError(f"bad flow {(s, d)} for {n} nodes")
        self.n = n
        self.flows: tuple[tuple[int, int], ...] = tuple((int(s), int(d)) for s, d in flows)
        self.queue_cap = int(queue_cap)
        self._slots = 0
        k = len(self.flows)
        self._backlogged = np.zeros((n, k), dtype=np.bool_)
        self._backlogged[[s for s, _ in self.flows], np.arange(k)] = True
        self._loads: tuple[float | None, ...] = (None,) * k
        self._payloads: tuple[int, ...] | None = None
        self._source_dropped = np.zeros(k, dtype=np.int64)
        self._stream_rng: np.random.Generator | None = None
        self._next_frame = np.zeros(k, dtype=np.int64)  # first frame index not drawn yet
        self._pending: list[list[float]] = [[] for _ in range(k)]  # drawn, not yet arrived

    def set_sources(
        self, loads: Sequence[float | None], rng: np.random.Generator, payloads: Sequence[int] | None = None
    ) -> None:
        """Give the flows their sources: a load in packets per slot, or None (backlogged).

        Call before the first slot. A stream offers frame m at slot time ``(m + u_m) / load``
        (u_m uniform in [0, 1), one draw per frame from ``rng``); it can be sent from the first
        slot that starts at or after that time. Backlogged flows draw nothing, so a network
        whose flows are all backlogged uses its generator exactly as without sources.

        Args:
            loads: (K,) packets per slot each source offers (> 0), or None for a backlog.
            rng: the generator of the frames' times (the network's own).
            payloads: (K,) data bytes per frame of every flow (the medium's frame length; None:
                unknown, left to the medium's default).

        Raises:
            ValueError: on a wrong count or a load that is not positive and finite, or after
                the first slot.
        """
        if len(loads) != self.k or self._slots or (payloads is not None and len(payloads) != self.k):
            raise ValueError(f"expected {self.k} loads and payloads before the first slot, got {len(loads)}")
        for load in loads:
            if load is not None and not (math.isfinite(load) and load > 0.0):
                raise ValueError(f"a load must be a positive number of packets per slot, got {load}")
        self._loads = tuple(None if x is None else float(x) for x in loads)
        self._payloads = None if payloads is None else tuple(int(b) for b in payloads)
        for f, (s, _) in enumerate(self.flows):
            self._backlogged[s, f] = self._loads[f] is None
        self._stream_rng = rng if any(x is not None for x in self._loads) else None

    @property
    def payloads(self) -> tuple[int, ...] | None:
        """(K,) data bytes per frame of every flow, if :meth:`set_sources` was told them."""
        return self._payloads

    @property
    def loads(self) -> tuple[float | None, ...]:
        """(K,) packets per slot each stream offers, None for a backlogged source."""
        return self._loads

    @property
    def ledger(self) -> FlowLedger:
        """The ledger itself (the runner's handle on sources and counts)."""
        return self

    def _stream_arrivals(self, slots: int) -> IntArray | None:
        """(slots, K) frames the streams offer in each of the next ``slots`` slots, or None.

        None when every source is backlogged (nothing is drawn). Frames whose time falls later
        are kept for the next call, so consecutive calls give the same frames as one long call.
        """
        if self._stream_rng is None or slots <= 0:
            return None
        start, end = self._slots, self._slots + slots
        out = np.zeros((slots, self.k), dtype=np.int64)
        for f, load in enumerate(self._loads):
            if load is None:
                continue
            last = max(int(self._next_frame[f]), math.ceil(end * load))  # frames m < end * load
            m = np.arange(int(self._next_frame[f]), last)
            drawn = (m + self._stream_rng.random(m.size)) / load
            times = np.concatenate([np.asarray(self._pending[f]), drawn])
            self._next_frame[f] = last
            at = np.ceil(times - 1e-9).astype(np.int64)  # the first slot starting at or after it
            now = at < end
            self._pending[f] = times[~now].tolist()
            np.add.at(out[:, f], np.maximum(at[now] - start, 0), 1)
        return out

    def _admit(self, frames: IntArray, alive: BoolArray) -> None:
        """Put one slot's offered frames (K,) into their source queues; a full queue drops them.

        A failed source offers nothing (its stream stops with it).
        """
        for f in np.flatnonzero(frames).tolist():
            s = self.flows[f][0]
            if not alive[s]:
                continue
            count = int(frames[f])
            room = max(0, self.queue_cap - int(self._queue[s][f]))
            taken = min(room, count)
            self._queue[s][f] += taken
            self._generated[f] += count
            self._dropped[s][f] += count - taken
            self._source_dropped[f] += count - taken

    @property
    def k(self) -> int:
        """Number of flows."""
        return len(self.flows)

    @property
    def slots(self) -> int:
        """Slots simulated so far."""
        return self._slots

    @property
    def queues(self) -> IntArray:
        """(N, K) packets queued at every relay and stream source (a backlog is not counted)."""
        return np.array(self._queue, dtype=np.int64)

    @property
    def queue_lengths(self) -> IntArray:
        """(N,) packets queued at every node, all flows."""
        return np.asarray(self.queues.sum(axis=1), dtype=np.int64)

    @property
    def generated(self) -> IntArray:
        """(K,) packets that left a backlogged source, or frames a stream's source offered."""
        return np.array(self._generated, dtype=np.int64)

    @property
    def delivered(self) -> IntArray:
        """(K,) packets delivered to their destination so far."""
        return np.array(self._delivered, dtype=np.int64)

    @property
    def dropped(self) -> IntArray:
        """(N, K) packets dropped at each node: full queue, back at the source, retries exhausted."""
        return np.array(self._dropped, dtype=np.int64)

    @property
    def source_dropped(self) -> IntArray:
        """(K,) frames a stream's source dropped because its queue was full (also in ``dropped``)."""
        return self._source_dropped.copy()

    @property
    def lost(self) -> IntArray:
        """(N, K) packets lost in the queue of a node that failed."""
        return np.array(self._lost, dtype=np.int64)
