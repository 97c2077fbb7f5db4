"""Control frames on the shared medium: each radio's queue, source routes and retries.

A control message (a neighbour broadcast, a position report, a coordinator command) is cut
by the codec into radio frames of at most ``max_payload`` bytes; each frame is one
:class:`ControlFrame` and is sent once per hop, with CSMA-CA like any frame (:mod:`.medium`).
A robot hands a message to its radio when its own control loop produces it
(:meth:`ControlQueues.hold` until then: the robots' loops are not synchronised). Every radio
keeps its frames in one FIFO of ``capacity`` frames (a full queue drops its oldest frame) and
sends them before any data; a frame older than ``max_age`` seconds is discarded (the
receiver's reassembler would drop it).

* A **broadcast** (the neighbour messages) goes one hop, once, unacknowledged: every robot
  that decodes it gets it (IEEE 802.15.4 broadcasts, and the XBee 802.15.4 firmware with
  ``RR = 0``, send one frame).
* A **unicast** (the centralized system's coordination) follows a source route fixed when it
  enters the network: the path of least expected transmissions (ETX, De Couto et al.,
  MobiCom 2003: ``1 / (p_ij p_ji)`` per hop, with the true mean success of the link both
  ways) over links whose mean success is at least ``MIN_ROUTE_SUCCESS``, recomputed every
  round from the true channel. It is an idealisation of DigiMesh's route discovery (routes
  are always current and found for free). Each hop is an acknowledged unicast with up to
  ``mac_retries`` retries; after that the frame is dropped.
"""

from __future__ import annotations

import heapq
import itertools
from collections import deque
from dataclasses import dataclass

import numpy as np

from commsnav.core.arrays import FloatArray, IntArray

BROADCAST = -1
MIN_ROUTE_SUCCESS = 0.1


@dataclass
class ControlFrame:
    """One radio frame of a control message on its way.

    Attributes:
        origin: the robot that sent the message.
        destination: the robot it is for, or ``BROADCAST``.
        payload: the frame's bytes (a codec chunk).
        born: when the message was handed to the radio, s.
        path: the receivers of a unicast in order (the last one is ``destination``).
        hop: index in ``path`` of the next receiver.
        attempts: failed attempts on the current hop.
    """

    origin: int
    destination: int
    payload: bytes
    born: float
    path: tuple[int, ...] = ()
    hop: int = 0
    attempts: int = 0

    @property
    def receiver(self) -> int:
        """The robot this frame is sent to next, or ``BROADCAST``."""
        return BROADCAST if self.destination == BROADCAST else self.path[self.hop]


class ControlQueues:
    """Every radio's FIFO of control frames.

    Attributes:
        pending: (N,) which radios hold a frame.
        dropped: (N,) frames each radio discarded (full queue, too old, retries exhausted, dead).
    """

    def __init__(self, n: int, capacity: int, max_age: float) -> None:
        self.capacity, self.max_age = capacity, max_age
        self._queues: list[deque[ControlFrame]] = [deque() for _ in range(n)]
        self.pending = np.zeros(n, dtype=np.bool_)
        self.dropped = np.zeros(n, dtype=np.int64)
        self._held: list[tuple[float, int, int, ControlFrame]] = []  # (release, order, node, frame)
        self._order = itertools.count()

    def hold(self, node: int, frame: ControlFrame, release: float) -> None:
        """Keep a frame with its robot until ``release`` (when the robot hands it to its radio)."""
        heapq.heappush(self._held, (release, next(self._order), node, frame))

    def release(self, now: float) -> list[int]:
        """Hand every frame due by ``now`` to its radio; returns the radios that got one."""
        held = self._held
        nodes: list[int] = []
        while held and held[0][0] <= now:  # (cheap when nothing is held)
            _, _, node, frame = heapq.heappop(self._held)
            self.push(node, frame)
            nodes.append(node)
        return nodes

    def releases_before(self, until: float) -> list[float]:
        """When the held frames due before ``until`` reach their radios, s."""
        return [h[0] for h in self._held if h[0] < until]

    def push(self, node: int, frame: ControlFrame) -> None:
        """Queue a frame at a radio (its oldest frame is dropped when the queue is full)."""
        q = self._queues[node]
        if len(q) >= self.capacity:
            q.popleft()
            self.dropped[node] += 1
        q.append(frame)
        self.pending[node] = True

    def head(self, node: int) -> ControlFrame:
        """The frame a radio sends next."""
        return self._queues[node][0]

    def pop(self, node: int) -> ControlFrame:
        """Remove and return a radio's head frame."""
        q = self._queues[node]
        frame = q.popleft()
        self.pending[node] = bool(q)
        return frame

    def drop_head(self, node: int) -> None:
        """Discard a radio's head frame (counted)."""
        self.pop(node)
        self.dropped[node] += 1

    def expire(self, now: float) -> None:
        """Discard frames older than ``max_age`` at the head of every queue."""
        for i in (self.pending).nonzero()[0].tolist():
            q = self._queues[i]
            while q and q[0].born < now - self.max_age:
                q.popleft()
                self.dropped[i] += 1
            self.pending[i] = bool(q)

    def clear(self, node: int) -> None:
        """Discard everything a radio holds (it failed)."""
        self.dropped[node] += len(self._queues[node])
        self._queues[node].clear()
        self.pending[node] = False
        kept = [h for h in self._held if h[2] != node]
        if len(kept) != len(self._held):
            self.dropped[node] += len(self._held) - len(kept)
            self._held = kept
            heapq.heapify(self._held)

    def __len__(self) -> int:
        return sum(len(q) for q in self._queues) + len(self._held)


def next_hops(mean: FloatArray) -> IntArray:
    """The first hop (N, N) of the least-ETX path from every robot to every other (-1: none).

    Floyd-Warshall with next-hop tracking, vectorised over pairs (N is a team, not a city).

    Args:
        mean: (N, N) true mean success probability of every ordered link.
    """
    p = np.asarray(mean, dtype=np.float64)
    n = p.shape[0]
    usable = (p >= MIN_ROUTE_SUCCESS) & (p.T >= MIN_ROUTE_SUCCESS)
    np.fill_diagonal(usable, False)
    cost = np.where(usable, 1.0 / np.maximum(p * p.T, 1e-12), np.inf)
    np.fill_diagonal(cost, 0.0)
    hop = np.where(usable, np.arange(n)[None, :], -1)
    for m in range(n):
        through = cost[:, m, None] + cost[None, m, :]
        better = through < cost
        cost = np.where(better, through, cost)
        hop = np.where(better, hop[:, m, None], hop)
    return np.asarray(hop, dtype=np.int64)


def route(hops: IntArray, origin: int, destination: int) -> tuple[int, ...] | None:
    """The receivers in order from ``origin`` to ``destination`` (None when unreachable)."""
    path: list[int] = []
    node = origin
    while node != destination:
        node = int(hops[node, destination])
        if node < 0 or len(path) >= hops.shape[0]:
            return None
        path.append(node)
    return tuple(path)
