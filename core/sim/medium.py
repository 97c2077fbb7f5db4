"""The shared radio medium: one half-duplex channel for the whole team, modelled on the XBee.

One slot is one frame time (``packet_rate`` slots per second, as in :mod:`.network`); rates
are normalised in packets per slot, so 1.0 is still a perfect link used all the time. In every
slot (docs/channel.md, "The medium"):

1. **What each radio tries.** A radio with a control frame queued sends it (control before
   data). Otherwise it draws (neighbour j, flow k) with probability ``alpha[i, j, k]``, the
   routing's time shares, and tries to send a packet of flow k to j if it holds one (a
   backlogged source always does, a stream's source holds its queue: :mod:`.ledger`); the
   rest of the slot it stays quiet. alpha is what a node *tries* to use;
   what it gets is decided below.
2. **Time on the air.** Every contender starts at a random offset within the slot. A data
   exchange (frame, acknowledgement, the radios' turnaround: the per-hop time the slot
   stands for) holds the channel from its start to the end of the slot; a control frame only
   for its airtime, ``(frame_overhead + bytes) * 8 / bitrate`` seconds (a 50-byte neighbour
   message: 2.3 ms of the 20 ms slot), placed so that it ends within the slot.
3. **Carrier sensing** (CSMA, IEEE 802.15.4 CCA mode 1). In start order, a contender defers
   (counted in ``deferred``) when the energy of the radios on the air at its start, started
   at least the vulnerable time before it, reaches the CCA threshold ``carrier_sense_dbm``.
   Two starts closer than the vulnerable time (CCA plus receive-to-transmit turnaround) do
   not see each other.
4. **Reception** (SINR with capture). A radio on the air while a frame arrives misses it
   (half-duplex). A listening radio locks onto the strongest of the frames that overlap in
   time; it decodes it with probability ``clip(mean_at_sinr(S / (1 + I)) + fading, 0, 1)``,
   where S is that link's SNR and I the sum of the SNRs of the frames overlapping it at the
   receiver. With nobody else on the air this is exactly the link's success probability
   without interference.
5. **Outcomes.** Data is unicast and acknowledged: a success moves the packet on exactly as
   in :mod:`.network`; a failed packet of a relay or a stream's source stays queued and is
   dropped after ``mac_retries`` retries (a backlogged source just tries again). Control frames follow
   :mod:`.mesh`.

A radio sends at most one frame per slot (its pipeline), so a control message costs its
sender one slot per frame and the others the frame's airtime. Conservation holds per flow at
all times: ``generated = delivered + queued + dropped + lost``. A reception lost to other
transmissions (one the receiver would have decoded alone, with the same draw) counts as a
collision at the receiver, half-duplex misses included.

Implementation: the draws of a call are made at once; the slots are stepped in order (a
packet received in one slot can be sent on in the next), each slot vectorised over the radios
with numpy; only the contenders' carrier sensing and the few control frames are walked in
Python.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from commsnav.core.arrays import BoolArray, FloatArray, IntArray
from commsnav.core.sim.mesh import BROADCAST, ControlFrame, ControlQueues, next_hops, route
from commsnav.core.sim.network import SHARE_TOL, FlowLedger
from commsnav.core.sim.radio import MediumConfig, MediumCounters, RateAtSinr, receptions
from commsnav.core.sim.truth import LinkState

SCALAR_SENDERS = 4  # up to this many data senders in a slot are applied one by one
Deliver = Callable[[int, bytes, float, float], None]  # (receiver, frame payload, received dBm, time)


class SharedMedium(FlowLedger):
    """Queues, control frames and counters of the shared medium (see the module docstring)."""

    def __init__(
        self,
        n: int,
        flows: Sequence[tuple[int, int]],
        queue_cap: int,
        config: MediumConfig,
        rng: np.random.Generator,
        rate_at_sinr: RateAtSinr,
        deliver: Deliver,
    ) -> None:
        """Create an idle medium.

        Args:
            n: number of radios.
            flows: (source, destination) of every flow, node indices.
            queue_cap: packets each relay queue holds, per (node, flow), >= 1.
            config: the medium's constants.
            rng: the only source of randomness.
            rate_at_sinr: the channel's mean rate at a linear SINR.
            deliver: called with (receiver, payload, received power in dBm, time) for every
                control frame that reaches a robot it is for (every decoder of a broadcast, the
                destination of a unicast).

        Raises:
            ValueError: on bad sizes, indices or a flow whose source is its destination.
        """
        super().__init__(n, flows, queue_cap)
        self.config = config
        k = len(self.flows)
        self._rng, self._rate, self._deliver = rng, rate_at_sinr, deliver
        self._sources = np.array([s for s, _ in self.flows])
        self._dests = np.array([d for _, d in self.flows])
        self._is_source = np.zeros((n, k), dtype=np.bool_)
        self._is_source[self._sources, np.arange(k)] = True
        self._queue: IntArray = np.zeros((n, k), dtype=np.int64)
        self._attempts = np.zeros((n, k), dtype=np.int64)
        self._generated: IntArray = np.zeros(k, dtype=np.int64)
        self._delivered: IntArray = np.zeros(k, dtype=np.int64)
        self._dropped: IntArray = np.zeros((n, k), dtype=np.int64)
        self._lost: IntArray = np.zeros((n, k), dtype=np.int64)
        self.control = ControlQueues(n, config.control_queue, config.max_age)
        self._data_slots, self._control_slots = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        self._deferred, self._collisions = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        self._links: LinkState | None = None
        self._routes: IntArray | None = None
        self._sensing = False
        self._ones = np.ones(n)
        self._nodes = np.arange(n)
        self._none = np.zeros(n, dtype=np.bool_)
        self._alpha: FloatArray | None = None
        self._cum = np.zeros((n, n * k))

    def counters(self) -> MediumCounters:
        """The per-robot counters so far."""
        return MediumCounters(self._data_slots.copy(), self._control_slots.copy(), self._deferred.copy(),
                              self._collisions.copy(), self.control.dropped.copy())

    # -- inputs ------------------------------------------------------------------------------
    def set_links(self, links: LinkState) -> None:
        """The true links until the next call (the world redraws them every round)."""
        self._links, self._routes = links, None
        cs = self.config.carrier_sense
        # can any radio ever sense the others (even all of them at once)? if not, skip CSMA
        self._sensing = cs is not None and bool(links.snr.sum(axis=0).max() >= cs)

    def send_control(
        self, origin: int, destination: int | None, payloads: Sequence[bytes], now: float,
        release: float | None = None,
    ) -> None:
        """Queue a control message's frames at its origin (``destination`` None: a broadcast).

        Args:
            origin: the sending robot.
            destination: the robot it is for, or None for a one-hop broadcast.
            payloads: its frames (codec chunks).
            now: when the message was produced (its age counts from here), s.
            release: when the robot hands it to its radio (default ``now``), s.
        """
        frames: list[ControlFrame] = []
        if destination is None:
            frames = [ControlFrame(origin, BROADCAST, payload, now) for payload in payloads]
        else:
            path = route(self._next_hops(), origin, destination)
            if path is None:
                self.control.dropped[origin] += len(payloads)  # no route: the radio gives up at once
                return
            frames = [ControlFrame(origin, destination, payload, now, path) for payload in payloads]
        for frame in frames:
            if release is not None and release > now:
                self.control.hold(origin, frame, release)
            else:
                self.control.push(origin, frame)

    def _next_hops(self) -> IntArray:
        if self._routes is None:
            self._routes = next_hops(self._need_links().mean)
        return self._routes

    def _need_links(self) -> LinkState:
        if self._links is None:
            raise ValueError("set_links must be called before the medium carries anything")
        return self._links

    # -- the slots ---------------------------------------------------------------------------
    def advance(self, alpha: FloatArray, alive: BoolArray, slots: int, now: float) -> IntArray:
        """Simulate ``slots`` slots from time ``now`` with fixed routing, links and liveness.

        Args:
            alpha: (N, N, K) time shares, >= 0, each node's sum over (j, k) at most 1.
            alive: (N,) which radios work; a dead radio's queues are emptied (``lost``, and the
                control frames into ``control_dropped``).
            slots: number of slots (>= 0).
            now: simulated time of the first slot, s.

        Returns:
            (K,) packets of every flow delivered during these slots.

        Raises:
            ValueError: on bad shapes or shares, or before :meth:`set_links`.
        """
        n, k = self.n, self.k
        alive = np.asarray(alive, dtype=np.bool_)
        if alpha is not self._alpha:  # the routing changes once a round: check and prepare it once
            a = np.asarray(alpha, dtype=np.float64)
            if a.shape != (n, n, k):
                raise ValueError(f"expected alpha {(n, n, k)}, got {a.shape}")
            shares = a.reshape(n, n * k)
            if np.any(shares < 0.0) or np.any(shares.sum(axis=1) > 1.0 + SHARE_TOL):
                raise ValueError("alpha must be >= 0 with every node's shares summing to at most 1")
            self._alpha, self._cum = alpha, np.cumsum(shares, axis=1)
        if alive.shape != (n,) or slots < 0:
            raise ValueError(f"expected alive {(n,)} and slots >= 0; got {alive.shape}, {slots}")
        links = self._need_links()
        if not alive.all():
            for i in (~alive).nonzero()[0].tolist():
                self._lost[i] += self._queue[i]
                self._queue[i] = 0
                self._attempts[i] = 0
                self.control.clear(i)
        self.control.expire(now)
        out = np.zeros(k, dtype=np.int64)
        if slots == 0:
            return out
        rng = self._rng
        choice = (self._cum[None, :, :] <= rng.random((slots, n, 1))).sum(axis=2)  # (slots, n); n*k: idle
        offsets = rng.random((slots, n))
        draws = rng.random((slots, n, n))
        nodes = self._nodes
        busy = choice < n * k
        targets = np.where(busy, choice // k, 0)
        flows = choice % k
        busy &= (targets != nodes) & alive
        backlogged = busy & self._backlogged[nodes, flows]  # backlogged sources always hold a packet
        relaying = busy & ~backlogged  # a relay sends only what it holds
        control, queue, slot_time = self.control, self._queue, self.config.slot_time
        arrivals = self._stream_arrivals(slots)  # FlowLedger: the streams' frames, None if all backlogged
        for s in range(slots):
            t = now + s * slot_time
            control.release(t)
            if arrivals is not None:
                self._admit(arrivals[s], alive)
            j, f = targets[s], flows[s]
            data = backlogged[s] | (relaying[s] & (queue[nodes, f] > 0))
            if control.pending.any():
                ctrl = control.pending & alive
                want = ctrl | (data & ~ctrl)
                if want.any():
                    self._slot(want, ctrl, j, f, offsets[s], draws[s], alive, links, t, out)
            elif data.any():
                self._slot(data, self._none, j, f, offsets[s], draws[s], alive, links, t, out)
        self._slots += slots
        return out

    def _airtime(self, ctrl_want: BoolArray, offsets: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Start and end of every contender's time on the air, as fractions of the slot.

        A data exchange (frame, acknowledgement, the radio's turnaround) holds the channel
        from its start to the end of the slot; a control frame only for its airtime, placed
        so that it ends within the slot.
        """
        start = offsets.copy()
        end = np.ones(self.n)
        for i in ctrl_want.nonzero()[0].tolist():
            length = self.config.airtime(len(self.control.head(i).payload))
            start[i] = offsets[i] * (1.0 - length)
            end[i] = start[i] + length
        return start, end

    def _carrier_sense(
        self, want: BoolArray, start: FloatArray, end: FloatArray, snr: FloatArray
    ) -> BoolArray:
        """Which contenders transmit: in start order, those that sense nobody on the air."""
        threshold = self.config.carrier_sense
        if threshold is None or not self._sensing:
            return want
        idx = want.nonzero()[0]
        if idx.size < 2:
            return want
        order = idx[np.argsort(start[idx])].tolist()
        tx = np.zeros(self.n, dtype=np.bool_)
        on_air: list[int] = []
        for i in order:
            heard = start[i] - self.config.vulnerable  # later starts are not seen yet
            energy = sum(snr[b, i] for b in on_air if start[b] < heard and end[b] > start[i])
            if energy < threshold:
                tx[i] = True
                on_air.append(i)
        return tx

    def _slot(self, want: BoolArray, ctrl: BoolArray, j: IntArray, f: IntArray, offsets: FloatArray,
              draw: FloatArray, alive: BoolArray, links: LinkState, now: float, out: IntArray) -> None:
        snr = links.snr
        ctrl_want = want & ctrl if ctrl is not self._none else ctrl
        has_ctrl = ctrl is not self._none and bool(ctrl_want.any())
        start, end = self._airtime(ctrl_want, offsets) if has_ctrl else (offsets, self._ones)
        tx = self._carrier_sense(want, start, end, snr)
        if tx is not want:
            self._deferred += want & ~tx
        rows = tx.nonzero()[0]
        u = draw[rows]
        alone = u < links.success[rows]  # what each radio would decode were the sender alone
        ok = alone & alive  # a sender's own column is 0 in success
        if rows.size > 1:
            ok &= receptions(rows, start, end, snr[rows], u, links.fading, self._rate)
        target = j[rows]
        if has_ctrl:
            is_ctrl = ctrl[rows]
            target = target.copy()
            for r in is_ctrl.nonzero()[0].tolist():
                target[r] = self.control.head(int(rows[r])).receiver
        # receptions lost to the others: a unicast counts at its receiver, a broadcast everywhere
        lost = alone & ~ok
        if lost.any():
            uni = target != BROADCAST
            lost[uni] &= self._nodes[None, :] == target[uni, None]
            self._collisions += (lost & alive).sum(axis=0)
        if has_ctrl:
            self._data(rows[~is_ctrl], j, f, ok[~is_ctrl], out)
            self._control(rows[is_ctrl], ok[is_ctrl], now, links)
        else:
            self._data(rows, j, f, ok, out)

    def _data(self, senders: IntArray, j: IntArray, f: IntArray, ok: BoolArray, out: IntArray) -> None:
        if senders.size == 0:
            return
        self._data_slots[senders] += 1
        if senders.size <= SCALAR_SENDERS:  # a few packets: plain integers beat array calls
            for r, i in enumerate(senders.tolist()):
                ji = int(j[i])
                self._data_one(i, ji, int(f[i]), bool(ok[r, ji]), out)
            return
        dj, df = j[senders], f[senders]
        success = ok[np.arange(senders.size), dj]
        relay = ~self._backlogged[senders, df]
        # a relay's failed packet waits for a retry; after mac_retries retries it is dropped
        fi, ff = senders[relay & ~success], df[relay & ~success]
        self._attempts[fi, ff] += 1
        give_up = self._attempts[fi, ff] > self.config.mac_retries
        gi, gf = fi[give_up], ff[give_up]
        self._queue[gi, gf] -= 1
        self._dropped[gi, gf] += 1
        self._attempts[gi, gf] = 0
        si, sf, sj = senders[success], df[success], dj[success]
        from_relay = relay[success]
        self._queue[si[from_relay], sf[from_relay]] -= 1
        self._attempts[si[from_relay], sf[from_relay]] = 0
        np.add.at(self._generated, sf[~from_relay], 1)
        at_dest = sj == self._dests[sf]
        np.add.at(self._delivered, sf[at_dest], 1)
        np.add.at(out, sf[at_dest], 1)
        back = ~at_dest & (sj == self._sources[sf])
        self._dropped[sj[back], sf[back]] += 1  # a routing loop back to the source
        onward = ~at_dest & ~back
        rj, rf = sj[onward], sf[onward]  # receivers are distinct: each decodes one frame
        full = self._queue[rj, rf] >= self.queue_cap
        self._dropped[rj[full], rf[full]] += 1
        self._queue[rj[~full], rf[~full]] += 1

    def _data_one(self, i: int, j: int, f: int, success: bool, out: IntArray) -> None:
        """The same as :meth:`_data` for a single sender, without the array machinery."""
        relay = not self._backlogged[i, f]
        if not success:
            if relay:
                self._attempts[i, f] += 1
                if self._attempts[i, f] > self.config.mac_retries:
                    self._queue[i, f] -= 1
                    self._dropped[i, f] += 1
                    self._attempts[i, f] = 0
            return
        if relay:
            self._queue[i, f] -= 1
            self._attempts[i, f] = 0
        else:
            self._generated[f] += 1
        if j == self._dests[f]:
            self._delivered[f] += 1
            out[f] += 1
        elif j == self._sources[f]:
            self._dropped[j, f] += 1
        elif self._queue[j, f] >= self.queue_cap:
            self._dropped[j, f] += 1
        else:
            self._queue[j, f] += 1

    def _control(self, senders: IntArray, ok: BoolArray, now: float, links: LinkState) -> None:
        if senders.size == 0:
            return
        self._control_slots[senders] += 1
        for r, i in enumerate(senders.tolist()):
            frame = self.control.head(i)
            if frame.destination == BROADCAST:
                self.control.pop(i)
                for rx in ok[r].nonzero()[0].tolist():
                    self._deliver(rx, frame.payload, self._dbm(links, i, rx), now)
                continue
            hop = frame.receiver
            if not ok[r, hop]:
                frame.attempts += 1
                if frame.attempts > self.config.mac_retries:
                    self.control.drop_head(i)
                continue
            self.control.pop(i)
            if hop == frame.destination:
                self._deliver(hop, frame.payload, self._dbm(links, i, hop), now)
            else:
                frame.hop, frame.attempts = frame.hop + 1, 0
                self.control.push(hop, frame)

    def _dbm(self, links: LinkState, sender: int, receiver: int) -> float:
        """Received power of a frame, dBm (what the XBee reports as RSSI)."""
        return self.config.noise_dbm + 10.0 * math.log10(max(float(links.snr[sender, receiver]), 1e-30))

    def record(self) -> dict[str, Any]:
        """The medium's constants for run.json."""
        c = self.config
        return {"model": "shared", "carrier_sense_snr": c.carrier_sense, "vulnerable_slots": c.vulnerable,
                "mac_retries": c.mac_retries, "control_queue": c.control_queue, "max_age": c.max_age}
