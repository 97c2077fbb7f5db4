"""A slotted packet network: the delivered rate at each destination is measured, not assumed.

Model (one slot = one packet time; ``packet_rate`` slots per simulated second):

* In every slot each alive node i draws at most one (neighbour j, flow k) with probability
  ``alpha[i, j, k]`` (the routing's time shares; the rest ``1 - sum_jk alpha[i, j, k]`` of the
  slot is idle). If it holds a packet of flow k it transmits it to j; if not, the share is
  wasted, exactly as a time share with nothing to send is.
* The reception succeeds with the link's current true probability ``p[i, j]`` (Bernoulli), and
  only if j is alive. A success moves the packet into j's queue for flow k, or counts it as
  delivered if j is flow k's destination. A failure leaves the packet at i (link-layer
  retransmission, as XBee acknowledged unicast does), so a relay forwards at
  ``min(inflow, alpha * p)`` and a chain carries ``min over hops of alpha * p``: the paper's
  rate model (eq. 1).
* There are no collisions and no half-duplex constraint: the paper's model already treats the
  shares as orthogonal airtime. Within a slot every decision uses the queues as they were at
  its start; packets received in a slot can be forwarded from the next slot on.
* Sources are backlogged: a video stream always has a packet to send, so the delivered rate
  measures what routing and channel can carry rather than what the source offered. A packet of
  flow k that is routed back to its own source is discarded (counted as dropped).
* Relays queue what they forward, one FIFO of ``queue_cap`` packets per (node, flow); an arrival
  to a full queue is dropped. A failed node neither sends nor receives, and what it had queued
  is lost (counted).

Rates are normalised as in the paper: 1.0 is one packet per slot, the rate of a perfect link
used all the time. Conservation holds per flow at all times::

    generated = delivered + queued + dropped + lost

where ``generated`` counts packets that left their source successfully.

Implementation: the random draws and every node's choice are vectorised over all slots of an
:meth:`PacketNetwork.advance` call and all nodes at once (alpha, p and alive are constant
during a call). Only successful transmissions can change a queue, so the sequential part walks
just those candidates in slot order with plain integers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from commsnav.core.arrays import BoolArray, FloatArray, IntArray

DEFAULT_QUEUE_CAP = 200
SHARE_TOL = 1e-6  # a node's shares may sum to 1 + SHARE_TOL (solver round-off)


def slots_between(t0: float, t1: float, packet_rate: float) -> int:
    """Number of packet slots that start in the simulated interval [t0, t1).

    Slot s starts at ``s / packet_rate``. Summing this over consecutive motion steps gives
    exactly ``floor(t * packet_rate)`` slots by time t, with no drift (e.g. 2, 3, 2, 3, ... for
    dt = 0.05 s at 50 slots/s).

    Args:
        t0: start of the interval, seconds.
        t1: end of the interval, seconds (>= t0).
        packet_rate: slots per second.

    Returns:
        The slot count.
    """
    eps = 1e-9  # t = k * dt in floating point may land just below a slot boundary
    return max(0, math.floor(t1 * packet_rate + eps) - math.floor(t0 * packet_rate + eps))


class FlowLedger:
    """The flows of a packet network and what became of their packets (shared by the networks).

    Subclasses keep ``_queue`` (N, K), ``_generated`` (K,), ``_delivered`` (K,), ``_dropped``
    and ``_lost`` (N, K) as lists or arrays of ints, and count ``_slots``.

    Attributes:
        n: number of nodes.
        flows: (source, destination) node indices of every flow.
        queue_cap: capacity of each relay queue, packets per (node, flow).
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
        """(N, K) packets queued at every relay for every flow (sources' backlog excluded)."""
        return np.array(self._queue, dtype=np.int64)

    @property
    def queue_lengths(self) -> IntArray:
        """(N,) packets queued at every node, all flows."""
        return np.asarray(self.queues.sum(axis=1), dtype=np.int64)

    @property
    def generated(self) -> IntArray:
        """(K,) packets that left their source successfully."""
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
    def lost(self) -> IntArray:
        """(N, K) packets lost in the queue of a node that failed."""
        return np.array(self._lost, dtype=np.int64)


class PacketNetwork(FlowLedger):
    """Queues and counters of a slotted packet network (see the module docstring)."""

    def __init__(
        self,
        n: int,
        flows: Sequence[tuple[int, int]],
        queue_cap: int,
        rng: np.random.Generator,
    ) -> None:
        """Create an empty network.

        Args:
            n: number of nodes.
            flows: (source, destination) pair of every flow, node indices.
            queue_cap: packets each relay queue holds, per (node, flow), >= 1.
            rng: the only source of randomness.

        Raises:
            ValueError: on bad sizes, indices or a flow whose source is its destination.
        """
        super().__init__(n, flows, queue_cap)
        self._rng = rng
        k = len(self.flows)
        self._sources = [s for s, _ in self.flows]
        self._dests = [d for _, d in self.flows]
        self._queue: list[list[int]] = [[0] * k for _ in range(n)]
        self._generated: list[int] = [0] * k
        self._delivered: list[int] = [0] * k
        self._dropped: list[list[int]] = [[0] * k for _ in range(n)]
        self._lost: list[list[int]] = [[0] * k for _ in range(n)]

    def advance(self, alpha: FloatArray, p: FloatArray, alive: BoolArray, slots: int) -> IntArray:
        """Simulate ``slots`` slots with fixed routing, channel and liveness.

        Args:
            alpha: (N, N, K) time shares, >= 0, each node's sum over (j, k) at most 1.
            p: (N, N) success probability of every ordered link, in [0, 1].
            alive: (N,) which nodes work; a dead node's queues are emptied into ``lost``.
            slots: number of slots (>= 0), e.g. from :func:`slots_between`.

        Returns:
            (K,) packets of every flow delivered during these slots.

        Raises:
            ValueError: on bad shapes or shares.
        """
        n, k = self.n, self.k
        alpha = np.asarray(alpha, dtype=np.float64)
        p = np.asarray(p, dtype=np.float64)
        alive = np.asarray(alive, dtype=np.bool_)
        if alpha.shape != (n, n, k) or p.shape != (n, n) or alive.shape != (n,) or slots < 0:
            raise ValueError(
                f"expected alpha {(n, n, k)}, p {(n, n)}, alive {(n,)}, slots >= 0; got "
                f"{alpha.shape}, {p.shape}, {alive.shape}, {slots}"
            )
        shares = alpha.reshape(n, n * k)
        if np.any(shares < 0.0) or np.any(shares.sum(axis=1) > 1.0 + SHARE_TOL):
            raise ValueError("alpha must be >= 0 with every node's shares summing to at most 1")
        self._lose_dead(alive)
        out = [0] * k
        if slots == 0:
            return np.zeros(k, dtype=np.int64)
        # Every node's choice in every slot: index into the flattened (j, k) shares, n*k = idle.
        cum = np.cumsum(shares, axis=1)
        u = self._rng.random((slots, n, 2))
        choice = (cum[None, :, :] <= u[:, :, 0:1]).sum(axis=2)  # (slots, n)
        busy = choice < n * k
        j = np.where(busy, choice // k, 0)
        ok = busy & alive[None, :] & alive[j] & (u[:, :, 1] < p[np.arange(n)[None, :], j])
        ok &= j != np.arange(n)[None, :]
        # Only successful transmissions can change state; walk them in slot order.
        ss, ii = np.nonzero(ok)
        if ss.size:
            jj = j[ss, ii].tolist()
            kk = (choice[ss, ii] % k).tolist()
            self._apply(ss.tolist(), ii.tolist(), jj, kk, out)
        self._slots += slots
        return np.array(out, dtype=np.int64)

    def _lose_dead(self, alive: BoolArray) -> None:
        for i in np.flatnonzero(~alive).tolist():
            qi, li = self._queue[i], self._lost[i]
            for f in range(self.k):
                li[f] += qi[f]
                qi[f] = 0

    def _apply(self, ss: list[int], ii: list[int], jj: list[int], kk: list[int], out: list[int]) -> None:
        q, cap = self._queue, self.queue_cap
        sources, dests = self._sources, self._dests
        pending: list[tuple[int, int]] = []
        current = ss[0]
        for s, i, j, f in zip(ss, ii, jj, kk, strict=True):
            if s != current:
                self._receive(pending, cap)
                pending.clear()
                current = s
            if i == sources[f]:
                self._generated[f] += 1
            elif q[i][f] > 0:
                q[i][f] -= 1
            else:
                continue  # nothing of flow f to send: the share is wasted
            if j == dests[f]:
                self._delivered[f] += 1
                out[f] += 1
            elif j == sources[f]:
                self._dropped[j][f] += 1  # a routing loop back to the source
            else:
                pending.append((j, f))
        self._receive(pending, cap)

    def _receive(self, pending: list[tuple[int, int]], cap: int) -> None:
        q = self._queue
        for j, f in pending:
            if q[j][f] < cap:
                q[j][f] += 1
            else:
                self._dropped[j][f] += 1


class SlidingRate:
    """Delivered rate of every flow over the last ``window_slots`` slots, packets per slot.

    :meth:`push` takes what one :meth:`PacketNetwork.advance` call delivered and how many slots
    it spanned; the count is spread evenly over those slots (a call reports totals, not the slot
    of each packet). The window always spans exactly the last ``window_slots`` slots (fewer at
    the start: the rate is then over the slots seen so far), so the estimate is unbiased and a
    call of 2-3 slots blurs it by at most its own length against a window of 100.
    """

    def __init__(self, window_slots: int, k: int) -> None:
        """Create an empty window.

        Args:
            window_slots: length of the window in slots (>= 1), e.g.
                ``round(window * packet_rate)``.
            k: number of flows.

        Raises:
            ValueError: on a non-positive window or flow count.
        """
        if window_slots < 1 or k < 1:
            raise ValueError(f"need window_slots >= 1 and k >= 1, got {window_slots}, {k}")
        self.window_slots = int(window_slots)
        self._ring = np.zeros((self.window_slots, k), dtype=np.float64)
        self._head = 0  # ring index of the next slot
        self._filled = 0

    @property
    def filled(self) -> int:
        """Slots the window currently covers (at most ``window_slots``)."""
        return self._filled

    def push(self, counts: IntArray, slots: int) -> None:
        """Add the packets delivered over the last ``slots`` slots.

        Args:
            counts: (K,) packets delivered per flow.
            slots: slots they were delivered in (>= 0; 0 with nonzero counts is an error).

        Raises:
            ValueError: on counts for zero slots or a bad shape.
        """
        c = np.asarray(counts, dtype=np.float64)
        if c.shape != self._ring.shape[1:] or slots < 0 or (slots == 0 and c.any()):
            raise ValueError(f"bad push: counts {c.shape}, slots {slots}")
        w = self.window_slots
        s = min(slots, w)
        if s == 0:
            return
        idx = (self._head + np.arange(s)) % w
        self._ring[idx] = c / slots
        self._head = int(idx[-1] + 1) % w
        self._filled = min(w, self._filled + slots)

    def rate(self) -> FloatArray:
        """(K,) delivered packets per slot over the window (zeros before any slot)."""
        if self._filled == 0:
            return np.zeros(self._ring.shape[1], dtype=np.float64)
        return np.asarray(self._ring.sum(axis=0) / self._filled, dtype=np.float64)
