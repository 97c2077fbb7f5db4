"""The shared medium's constants, its per-robot counters, and who hears whom in one slot.

:class:`MediumConfig` holds the constants of ``simulation.medium`` in the units the medium
works in (a slot, a linear SNR); :class:`MediumCounters` the per-robot counts the run log
records; :func:`receptions` decides, for the radios on the air in one slot, which receptions
the others leave possible (docs/channel.md, "The medium").
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from commsnav.core.arrays import BoolArray, FloatArray, IntArray
from commsnav.core.mission.world_spec import MediumSpec

RateAtSinr = Callable[[FloatArray], FloatArray]


@dataclass(frozen=True)
class MediumConfig:
    """The medium's constants (from ``simulation.medium`` and the channel's noise floor).

    Attributes:
        carrier_sense: CCA threshold as a linear SNR (energy over the noise floor), or None.
        vulnerable: the vulnerable time as a fraction of a slot.
        mac_retries: unicast retries after a failed attempt.
        control_queue: control frames a radio holds.
        max_age: control frames older than this are discarded, s.
        slot_time: seconds per slot.
        byte_time: seconds on the air per byte (8 / bitrate).
        frame_overhead: bytes on the air around a frame's payload.
        noise_dbm: the channel's noise floor (received powers are reported in dBm).
    """

    carrier_sense: float | None
    vulnerable: float
    mac_retries: int
    control_queue: int
    max_age: float
    slot_time: float
    byte_time: float = 8.0 / 250_000.0
    frame_overhead: int = 23
    noise_dbm: float = -70.0

    def airtime(self, payload_bytes: int) -> float:
        """A control frame's time on the air as a fraction of a slot (at most 1)."""
        return min(1.0, (self.frame_overhead + payload_bytes) * self.byte_time / self.slot_time)

    @classmethod
    def from_spec(cls, spec: MediumSpec, noise_dbm: float, packet_rate: float) -> MediumConfig:
        """The constants of a mission's medium section."""
        cs = None if spec.carrier_sense_dbm is None else 10.0 ** ((spec.carrier_sense_dbm - noise_dbm) / 10.0)
        return cls(cs, spec.vulnerable_time * packet_rate, spec.mac_retries, spec.control_queue,
                   spec.max_age, 1.0 / packet_rate, 8.0 / spec.bitrate, spec.frame_overhead, noise_dbm)


@dataclass(frozen=True)
class MediumCounters:
    """Per-robot counts since the start of the run (each (N,) int64).

    Attributes:
        data_slots: slots in which the robot sent a data packet.
        control_slots: slots in which it sent a control frame (its control airtime).
        deferred: slots in which it wanted to send but sensed the medium busy.
        collisions: receptions it lost to other transmissions (its own included).
        control_dropped: control frames it discarded (queue full, too old, retries, failure).
    """

    data_slots: IntArray
    control_slots: IntArray
    deferred: IntArray
    collisions: IntArray
    control_dropped: IntArray

    NAMES = ("data_slots", "control_slots", "deferred", "collisions", "control_dropped")

    @classmethod
    def zeros(cls, n: int) -> MediumCounters:
        """No counts (the ideal medium has none)."""
        return cls(*(np.zeros(n, dtype=np.int64) for _ in cls.NAMES))

    def per_robot(self, ids: Sequence[str]) -> dict[str, dict[str, int]]:
        """``{robot id: {counter: value}}`` for run.json."""
        return {rid: {name: int(getattr(self, name)[i]) for name in self.NAMES} for i, rid in enumerate(ids)}


def receptions(rows: IntArray, start: FloatArray, end: FloatArray, sig: FloatArray, u: FloatArray,
               fading: FloatArray, rate: RateAtSinr) -> BoolArray:
    """Which frames survive the others on the air (half-duplex, capture, SINR).

    Args:
        rows: (m,) the radios on the air, m >= 2.
        start: (N,) when each radio's time on the air starts, fraction of the slot.
        end: (N,) when it ends.
        sig: (m, N) each transmitter's SNR at every radio.
        u: (m, N) the reception draws.
        fading: (N, N) this round's fast fading on the success probability.
        rate: the channel's mean rate at a linear SINR.

    Returns:
        (m, N): frame of ``rows[a]`` decoded at radio r, as far as the others allow (the caller
        also requires the draw to succeed alone and the receiver to be alive).
    """
    if rows.size == 2:  # the common case, written out
        a, b = int(rows[0]), int(rows[1])
        if not (start[a] < end[b] and start[b] < end[a]):
            return np.ones(sig.shape, dtype=np.bool_)
        p = rate(sig / (1.0 + sig[::-1])) + fading[rows]
        ok = (u < p) & (sig > sig[::-1])  # the stronger is captured (equal ones: neither)
        ok[0, b] = ok[1, a] = False  # both on the air: neither hears the other
        return np.asarray(ok, dtype=np.bool_)
    s0, e0 = start[rows], end[rows]
    overlap = (s0[:, None] < e0[None, :]) & (s0[None, :] < e0[:, None]) & _off_diagonal(rows.size)
    if not overlap.any():
        return np.ones(sig.shape, dtype=np.bool_)
    listening = np.ones(sig.shape, dtype=np.bool_)
    listening[:, rows] = ~overlap  # a radio on the air while a frame arrives misses it
    others = overlap.astype(np.float64) @ sig  # SNR of the frames overlapping each one
    # a receiver locks onto the strongest of the overlapping frames (equal ones: neither)
    strongest = sig > np.where(overlap[:, :, None], sig[None, :, :], -1.0).max(axis=1)
    p = rate(sig / (1.0 + others)) + fading[rows]
    return np.asarray((u < p) & listening & strongest, dtype=np.bool_)


@functools.lru_cache(maxsize=64)
def _off_diagonal(m: int) -> BoolArray:
    return ~np.eye(m, dtype=np.bool_)
