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
* Sources (:class:`FlowLedger`): a flow's source is either **backlogged** (``saturate``: it
  always has a packet to send, so the delivered rate measures what routing and channel can
  carry) or a **stream** of a stated load: one frame per frame interval ``1 / load`` at a
  uniform time within it (periodic with jitter, a video encoder's picture clock), into a source
  queue of ``queue_cap`` frames; a frame that finds it full is dropped at the source (counted
  in ``source_dropped`` and in ``dropped``). A stream's source sends only what its queue holds,
  as a relay does. A packet of flow k that is routed back to its own source is discarded
  (counted as dropped).
* Relays queue what they forward, one FIFO of ``queue_cap`` packets per (node, flow); an arrival
  to a full queue is dropped. A failed node neither sends nor receives, and what it had queued
  is lost (counted).

Rates are normalised as in the paper: 1.0 is one packet per slot, the rate of a perfect link
used all the time (:class:`StreamWindow` turns a stream's count into the share of it that
arrives). Conservation holds per flow at all times::

    generated = delivered + queued + dropped + lost

where ``generated`` counts, for a backlogged source, packets that left it successfully, and
for a stream every frame its source offered (the source queue is part of ``queued``, its
overflow part of ``dropped``).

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
from commsnav.core.sim.ledger import FlowLedger

__all__ = [
    "DEFAULT_QUEUE_CAP", "SHARE_TOL", "FlowLedger", "PacketNetwork", "SlidingRate", "StreamWindow",
    "slots_between",
]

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
        arrivals = self._stream_arrivals(slots)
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
        if arrivals is None:
            if ss.size:
                jj = j[ss, ii].tolist()
                kk = (choice[ss, ii] % k).tolist()
                self._apply(ss.tolist(), ii.tolist(), jj, kk, out)
        else:
            self._apply_streams(ss, ii, j[ss, ii], choice[ss, ii] % k, arrivals, alive, out)
        self._slots += slots
        return np.array(out, dtype=np.int64)

    def _apply_streams(self, ss: IntArray, ii: IntArray, jj: IntArray, kk: IntArray, arrivals: IntArray,
                       alive: BoolArray, out: list[int]) -> None:
        """:meth:`_apply` with the streams' frames admitted to their source queues slot by slot.

        The frames of slot s enter their queues before the transmissions of slot s, so the
        successful candidates are applied in runs between the slots that bring frames.
        """
        sl, il, jl, kl = ss.tolist(), ii.tolist(), jj.tolist(), kk.tolist()
        done = 0
        for slot in np.flatnonzero(arrivals.any(axis=1)).tolist():
            upto = int(np.searchsorted(ss, slot, side="left"))
            if upto > done:
                self._apply(sl[done:upto], il[done:upto], jl[done:upto], kl[done:upto], out)
                done = upto
            self._admit(arrivals[slot], alive)
        if done < len(sl):
            self._apply(sl[done:], il[done:], jl[done:], kl[done:], out)

    def _lose_dead(self, alive: BoolArray) -> None:
        for i in np.flatnonzero(~alive).tolist():
            qi, li = self._queue[i], self._lost[i]
            for f in range(self.k):
                li[f] += qi[f]
                qi[f] = 0

    def _apply(self, ss: list[int], ii: list[int], jj: list[int], kk: list[int], out: list[int]) -> None:
        q, cap = self._queue, self.queue_cap
        sources, dests = self._sources, self._dests
        backlogged = self._backlogged.tolist()
        pending: list[tuple[int, int]] = []
        current = ss[0]
        for s, i, j, f in zip(ss, ii, jj, kk, strict=True):
            if s != current:
                self._receive(pending, cap)
                pending.clear()
                current = s
            if backlogged[i][f]:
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


class StreamWindow:
    """What every flow delivers over the last ``window_slots`` slots, in the flow's own unit.

    Two :class:`SlidingRate` windows of the same length count the frames delivered at each
    destination and the frames offered at each source (a stream's frames, or for a backlogged
    source the packets that left it). :meth:`rate` is what a flow's ``a_min`` is compared with:
    for a stream the **share of it that arrives**, delivered over offered frames in the window
    (0 while nothing was offered; above 1 for a while when a source queue drains after an
    outage); for a backlogged source the delivered **packets per slot**, exactly the
    :class:`SlidingRate` it always was.
    """

    def __init__(self, window_slots: int, loads: Sequence[float | None], packet_rate: float) -> None:
        """Create an empty window.

        Args:
            window_slots: length of the window in slots (>= 1).
            loads: (K,) packets per slot of every stream, None for a backlogged source.
            packet_rate: slots per second (for the frames-per-second figures).

        Raises:
            ValueError: on a non-positive window, no flow or a non-positive packet rate.
        """
        if packet_rate <= 0.0:
            raise ValueError(f"need packet_rate > 0, got {packet_rate}")
        self._delivered = SlidingRate(window_slots, len(loads))
        self._offered = SlidingRate(window_slots, len(loads))
        self._stream = np.array([x is not None for x in loads], dtype=np.bool_)
        self.packet_rate = float(packet_rate)

    @property
    def streams(self) -> BoolArray:
        """(K,) which flows are streams (their rate is a share), the others backlogged."""
        return self._stream.copy()

    def push(self, delivered: IntArray, offered: IntArray, slots: int) -> None:
        """Add what the last ``slots`` slots delivered and offered, (K,) each."""
        self._delivered.push(delivered, slots)
        self._offered.push(offered, slots)

    def rate(self) -> FloatArray:
        """(K,) the share of each stream that arrived, or a backlogged flow's packets per slot."""
        delivered, offered = self._delivered.rate(), self._offered.rate()
        share = np.divide(delivered, offered, out=np.zeros_like(delivered), where=offered > 0.0)
        return np.where(self._stream, share, delivered)

    def delivered_fps(self) -> FloatArray:
        """(K,) frames per second delivered at each destination over the window."""
        return self._delivered.rate() * self.packet_rate

    def offered_fps(self) -> FloatArray:
        """(K,) frames per second offered at each source over the window."""
        return self._offered.rate() * self.packet_rate
