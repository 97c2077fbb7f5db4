"""The flows' own packets over the mesh, forwarded as the routing decides, measured at the destination.

The same rules as the simulator's packet network (``core/sim/network.py``), on real radios:

* time is cut into the mission's ``packet_rate`` slots per second (``slots_between``); in each
  slot a robot draws at most one (next hop j, flow k) with probability ``alpha[j, k]``, its
  current routing row, and sends one packet of flow k to j if it holds one;
* the source is backlogged: it always has a packet (a sequence-numbered test pattern, like
  iperf), unless the flow's data comes from a local UDP port, when it sends what arrived;
* a packet goes as an acknowledged unicast (the XBee's acknowledgement and retries); one that
  the XBee could not deliver goes back to the front of the queue (the link-layer
  retransmission the simulator assumes), so a relay forwards at most what it received;
* relays queue ``DEFAULT_QUEUE_CAP`` packets per flow (an arrival to a full queue is dropped,
  as is a packet routed back to its own source);
* a packet carries the start of the source's slot it was sent in; the destination counts each
  (flow, sequence number) once, and its delivered rate is :class:`~.delivered.DeliveredWindow`
  over ``window`` seconds of the source's slots (ending ``lag`` slots back, one controller
  round): packets per slot, 1.0 a perfect link used all the time, normalised as the simulator's
  :class:`~commsnav.core.sim.network.SlidingRate`, and never above 1.

A slot's decision is made when the agent's round comes (10 Hz, ~5 slots at once), so packets
leave in bursts of a round's slots; the counts per slot are the simulator's.
"""

from __future__ import annotations

import socket
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.control.auth import OVERHEAD
from commsnav.core.sim.network import DEFAULT_QUEUE_CAP, slots_between
from commsnav.deploy.delivered import DeliveredWindow
from commsnav.deploy.wire import FLOW, FLOW_HEADER, FlowPacket, WireError, test_pattern
from commsnav.drivers.radio_link import ControlFrame, RadioLink

FLOW_COLUMNS = (
    "t",
    "robot",
    "flow",
    "slots",
    "generated",
    "forwarded",
    "received",
    "queued",
    "dropped",
    "tx_failed",
    "max_hops",
    "counted",
    "rate",
    "estimate",
)


@dataclass
class FlowCounters:
    """Counts of one flow at one robot (cumulative)."""

    generated: int = 0  # packets that left this robot as the source (acknowledged by the next hop)
    forwarded: int = 0  # packets relayed on (acknowledged)
    received: int = 0  # distinct packets that arrived here as the destination
    dropped: int = 0  # full queue, back at the source, or a UDP datagram too big
    tx_failed: int = 0  # unicasts the XBee could not deliver (the packet was queued again)
    duplicates: int = 0  # packets that arrived again at the destination (not counted twice)
    late: int = 0  # distinct packets that arrived after their slot left the rate window
    max_hops: int = 0
    hops: dict[int, int] = field(default_factory=dict)  # at the destination: packets by hop count


def slot_of(t: float, packet_rate: float, floor: bool = False) -> int:
    """The slot that starts at mission time ``t`` (``floor``: the slot under way at ``t``)."""
    x = t * packet_rate
    return int(np.floor(x + 1e-9)) if floor else int(round(x))


class FlowTraffic:
    """One robot's part of every flow (see the module docstring).

    Args:
        index: this robot's index; flows: (source, destination) index of every flow.
        packet_rate: slots per second; window: the rate window, s (the mission's simulation).
        radio: the radio; rng: the slot draws.
        packet_size: data bytes of a test-pattern packet (None: as many as a frame holds).
        udp_in: flow -> local UDP port the source reads its data from.
        udp_out: flow -> local UDP port the destination writes the data it receives to.
        queue_cap: packets per relay queue.
        lag: slots between the destination's slot and the end of its rate window (one round's).
    """

    def __init__(
        self,
        index: int,
        flows: list[tuple[int, int]],
        packet_rate: float,
        window: float,
        radio: RadioLink,
        rng: np.random.Generator,
        packet_size: int | None = None,
        udp_in: dict[int, int] | None = None,
        udp_out: dict[int, int] | None = None,
        queue_cap: int = DEFAULT_QUEUE_CAP,
        lag: int = 0,
    ) -> None:
        self.index, self.flows, self.packet_rate, self.radio, self.rng = index, flows, packet_rate, radio, rng
        k = len(flows)
        self.room = radio.max_payload - OVERHEAD - FLOW_HEADER
        self.packet_size = self.room if packet_size is None else min(packet_size, self.room)
        self.window = DeliveredWindow(max(1, int(round(window * packet_rate))), k, lag)
        self.counters = [FlowCounters() for _ in range(k)]
        self.queues: list[deque[FlowPacket]] = [deque() for _ in range(k)]
        self.queue_cap = queue_cap
        self.slots = 0
        self._next_seq = [0] * k
        self._seen: list[set[int]] = [set() for _ in range(k)]
        self._in_flight = [0] * k
        self._results: deque[tuple[int, FlowPacket, bool, bool]] = deque()
        self._lock = threading.Lock()
        self._udp_in: dict[int, socket.socket] = {}
        self._udp_out = dict(udp_out or {})
        self._out_sock: socket.socket | None = None
        for f, port in (udp_in or {}).items():
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind(("127.0.0.1", port))
            sock.setblocking(False)
            self._udp_in[f] = sock
        if self._udp_out:
            self._out_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def receive(self, cf: ControlFrame) -> None:
        """Take a FLOW frame from a neighbour: count it here, or queue it to forward."""
        try:
            packet = FlowPacket.decode(cf.frame.body)
        except WireError:
            return
        f = packet.flow
        if not 0 <= f < len(self.flows):
            return
        source, dest = self.flows[f]
        c = self.counters[f]
        if dest == self.index:
            if packet.seq in self._seen[f]:
                c.duplicates += 1
                return
            self._seen[f].add(packet.seq)
            c.received += 1
            c.max_hops = max(c.max_hops, packet.hops)
            c.hops[packet.hops] = c.hops.get(packet.hops, 0) + 1
            if not self.window.add(f, slot_of(packet.sent_t, self.packet_rate)):
                c.late += 1
            if f in self._udp_out and self._out_sock is not None:
                try:
                    self._out_sock.sendto(packet.data, ("127.0.0.1", self._udp_out[f]))
                except OSError:
                    pass
        elif source == self.index or len(self.queues[f]) >= self.queue_cap:
            c.dropped += 1
        else:
            self.queues[f].append(packet)

    def advance(self, t0: float, t1: float, alpha: FloatArray) -> int:
        """Run the slots that start in [t0, t1) with this robot's routing row ``alpha`` (N, K).

        Returns:
            The number of slots.
        """
        self._settle()
        self._read_udp(t1)
        slots = slots_between(t0, t1, self.packet_rate)
        n, k = alpha.shape
        shares = np.clip(np.asarray(alpha, dtype=np.float64), 0.0, None).reshape(n * k)
        total = shares.sum()
        if total > 1.0:
            shares = shares / total
        cum = np.cumsum(shares)
        first = slot_of(t0, self.packet_rate, floor=True)
        for i, u in enumerate(self.rng.random(slots)):
            choice = int(np.searchsorted(cum, u, side="right"))
            if choice >= n * k:
                continue
            j, f = divmod(choice, k)
            if j != self.index:
                self._send_one(j, f, (first + i) / self.packet_rate)
        self.window.advance(slot_of(t1, self.packet_rate, floor=True))
        self.slots += slots
        return slots

    def rate(self) -> FloatArray:
        """(K,) delivered packets per slot over the window (meaningful at the destination)."""
        return self.window.rate()

    def rows(self, t: float, robot: str, labels: list[str], estimate: FloatArray) -> list[list[Any]]:
        """This round's flows.csv rows (FLOW_COLUMNS)."""
        out = []
        rate, counted = self.rate(), self.window.counts()
        for f, c in enumerate(self.counters):
            dest = self.flows[f][1] == self.index
            out.append(
                [
                    round(t, 4),
                    robot,
                    labels[f],
                    self.slots,
                    c.generated,
                    c.forwarded,
                    c.received,
                    len(self.queues[f]) + self._in_flight[f],
                    c.dropped,
                    c.tx_failed,
                    c.max_hops,
                    int(counted[f]) if dest else 0,
                    round(float(rate[f]), 5) if dest else "nan",
                    round(float(estimate[f]), 5) if dest else "nan",
                ]
            )
        return out

    def summary(self) -> list[dict[str, Any]]:
        """Per-flow counters for run.json."""
        return [
            {
                "generated": c.generated,
                "forwarded": c.forwarded,
                "received": c.received,
                "dropped": c.dropped,
                "tx_failed": c.tx_failed,
                "duplicates": c.duplicates,
                "late": c.late,
                "max_hops": c.max_hops,
                "hops": {str(h): v for h, v in sorted(c.hops.items())},
                "slots": self.slots,
            }
            for c in self.counters
        ]

    def close(self) -> None:
        """Close the UDP sockets."""
        for sock in self._udp_in.values():
            sock.close()
        if self._out_sock is not None:
            self._out_sock.close()

    def _send_one(self, j: int, f: int, t: float) -> None:
        """Send one packet of flow ``f`` to ``j`` in the slot starting at mission time ``t``."""
        source, dest = self.flows[f]
        if j == source:
            return  # a share towards the flow's own source carries nothing
        from_source = source == self.index
        if self.queues[f]:
            packet = self.queues[f].popleft()
        elif from_source and f not in self._udp_in:
            seq = self._next_seq[f]
            self._next_seq[f] += 1
            packet = FlowPacket(f, seq, 0, float(t), test_pattern(seq, self.packet_size))
        else:
            return  # nothing of this flow to send: the share is wasted
        # the source stamps the slot it sends in (also a retry's: that slot made no new packet)
        sent_t = float(t) if from_source else packet.sent_t
        hop = FlowPacket(packet.flow, packet.seq, packet.hops + 1, sent_t, packet.data)

        def settled(delivered: bool) -> None:
            with self._lock:
                self._results.append((f, packet, delivered, from_source))

        self._in_flight[f] += 1
        if not self.radio.send(FLOW, hop.encode(), j, settled):
            self._in_flight[f] -= 1
            self.queues[f].appendleft(packet)

    def _settle(self) -> None:
        with self._lock:
            results = list(self._results)
            self._results.clear()
        for f, packet, delivered, from_source in results:
            self._in_flight[f] -= 1
            c = self.counters[f]
            if delivered:
                if from_source:
                    c.generated += 1
                else:
                    c.forwarded += 1
            else:
                c.tx_failed += 1
                self.queues[f].appendleft(packet)

    def _read_udp(self, t: float) -> None:
        for f, sock in self._udp_in.items():
            while len(self.queues[f]) < self.queue_cap:
                try:
                    data = sock.recv(4096)
                except (BlockingIOError, OSError):
                    break
                if len(data) > self.room:
                    self.counters[f].dropped += 1
                    continue
                seq = self._next_seq[f]
                self._next_seq[f] += 1
                self.queues[f].append(FlowPacket(f, seq, 0, float(t), data))
