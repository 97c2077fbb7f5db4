"""Authenticated radio frames: a sequence number and a truncated HMAC-SHA256 on every payload.

Pure (no I/O): the onboard radio seals and opens every payload with it, and the simulator can
size control traffic with :data:`OVERHEAD` (it lives in ``core`` for that reason, next to
:mod:`commsnav.core.control.codec`, whose chunks it wraps). Reading and writing the key file
is I/O and lives in ``drivers/keyfile.py``.

Frame (one radio payload, little-endian)::

    offset size field
    0      1    kind      what the body is (a neighbour-message chunk, a plan chunk, ...)
    1      1    sender    robot index 0..255
    2      6    seq       u48 frame sequence number of the sender, +1 per frame
    8      ...  body
    -8     8    tag       HMAC-SHA256(key, team || header || body), first 8 bytes

:data:`OVERHEAD` = 16 bytes per payload. The tag covers the mission's u16 team tag too, so a
frame of another mission (or sealed with another key) fails like a forged one.

Replay protection: a sender starts its counter at the wall clock in milliseconds when its
radio opens and adds 1 per frame. As long as it sends fewer than 1000 frames per second (an
XBee manages about 100), a restarted sender begins above every number it used before, so
receivers need no shared state with it: :class:`ReplayWindow` accepts a number it has not seen
that is above, or at most ``window`` below, the newest one accepted from that sender (the
IPsec anti-replay window, RFC 4303 section 3.4.3). Needs a robot clock that does not step back
by more than the time since the last run (keep NTP on); a receiver that restarted accepts the
first frame it hears from each sender, whatever its number.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
from dataclasses import dataclass, field
from typing import Literal

HEADER = struct.Struct("<BB6s")
TAG_SIZE = 8
OVERHEAD = HEADER.size + TAG_SIZE
KEY_SIZE = 32
SEQ_MASK = (1 << 48) - 1
DEFAULT_WINDOW = 256

Verdict = Literal["ok", "malformed", "bad_tag", "replayed"]


class AuthError(ValueError):
    """A key of the wrong size."""


@dataclass(frozen=True)
class Frame:
    """An opened (authenticated) frame."""

    kind: int
    sender: int
    seq: int
    body: bytes


def _tag(key: bytes, team: int, signed: bytes) -> bytes:
    return hmac.new(key, struct.pack("<H", team & 0xFFFF) + signed, hashlib.sha256).digest()[:TAG_SIZE]


def check_key(key: bytes) -> bytes:
    """Return the key if it has :data:`KEY_SIZE` bytes.

    Raises:
        AuthError: another size.
    """
    if len(key) != KEY_SIZE:
        raise AuthError(f"a mission key has {KEY_SIZE} bytes, got {len(key)}")
    return key


def seal(key: bytes, team: int, kind: int, sender: int, seq: int, body: bytes) -> bytes:
    """Wrap a body in an authenticated frame (see the module docstring)."""
    head = HEADER.pack(kind & 0xFF, sender & 0xFF, (seq & SEQ_MASK).to_bytes(6, "little"))
    signed = head + body
    return signed + _tag(key, team, signed)


def unseal(key: bytes, team: int, payload: bytes) -> Frame | None:
    """The frame in a payload if its tag is right, else None (forged, corrupted or foreign)."""
    if len(payload) < OVERHEAD:
        return None
    signed, tag = payload[:-TAG_SIZE], payload[-TAG_SIZE:]
    if not hmac.compare_digest(tag, _tag(key, team, signed)):
        return None
    kind, sender, seq = HEADER.unpack_from(signed)
    return Frame(kind, sender, int.from_bytes(seq, "little"), bytes(signed[HEADER.size :]))


@dataclass
class _Seen:
    newest: int
    bits: int = 1  # bit b set: newest - b was accepted


@dataclass
class ReplayWindow:
    """Per-sender anti-replay window over u48 sequence numbers (RFC 4303 style)."""

    window: int = DEFAULT_WINDOW
    _senders: dict[int, _Seen] = field(default_factory=dict)

    def accept(self, sender: int, seq: int) -> bool:
        """Record ``seq`` from ``sender``; False if it was seen or is too old (a replay)."""
        seen = self._senders.get(sender)
        if seen is None:
            self._senders[sender] = _Seen(seq)
            return True
        if seq > seen.newest:
            shift = seq - seen.newest
            seen.bits = ((seen.bits << shift) | 1) & ((1 << self.window) - 1) if shift < self.window else 1
            seen.newest = seq
            return True
        back = seen.newest - seq
        if back >= self.window or seen.bits >> back & 1:
            return False
        seen.bits |= 1 << back
        return True


@dataclass
class AuthCounters:
    """What :class:`FrameOpener` dropped, by reason (for the run log)."""

    accepted: int = 0
    malformed: int = 0
    bad_tag: int = 0
    replayed: int = 0

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain dict."""
        return {
            "accepted": self.accepted,
            "malformed": self.malformed,
            "bad_tag": self.bad_tag,
            "replayed": self.replayed,
        }


class FrameOpener:
    """Checks every received payload: tag, then the sender's replay window.

    Args:
        key: the mission key (:data:`KEY_SIZE` bytes).
        team: the mission's u16 team tag.
        window: replay window per sender, frames.
    """

    def __init__(self, key: bytes, team: int, window: int = DEFAULT_WINDOW) -> None:
        self.key, self.team = check_key(key), team & 0xFFFF
        self.replay = ReplayWindow(window)
        self.counters = AuthCounters()

    def check(self, payload: bytes, own: int | None = None, own_seq: int = 0) -> tuple[Verdict, Frame | None]:
        """The verdict on a payload and, when ``ok``, its frame.

        Args:
            payload: the radio payload.
            own: the receiver's own index: a frame in its name numbered at most ``own_seq`` (the
                last number it used) is its own frame played back, a replay.
            own_seq: the receiver's last sequence number.
        """
        if len(payload) < OVERHEAD:
            self.counters.malformed += 1
            return "malformed", None
        frame = unseal(self.key, self.team, payload)
        if frame is None:
            self.counters.bad_tag += 1
            return "bad_tag", None
        if (frame.sender == own and frame.seq <= own_seq) or not self.replay.accept(frame.sender, frame.seq):
            self.counters.replayed += 1
            return "replayed", None
        self.counters.accepted += 1
        return "ok", frame


class FrameSealer:
    """Seals this robot's frames with its own increasing sequence numbers.

    Args:
        key: the mission key; team: the team tag; sender: this robot's index.
        first_seq: the first sequence number (the wall clock in ms when the radio opens).
    """

    def __init__(self, key: bytes, team: int, sender: int, first_seq: int) -> None:
        self.key, self.team, self.sender = check_key(key), team & 0xFFFF, sender
        self.seq = first_seq & SEQ_MASK

    def seal(self, kind: int, body: bytes) -> bytes:
        """The next frame of this sender."""
        self.seq = (self.seq + 1) & SEQ_MASK
        return seal(self.key, self.team, kind, self.sender, self.seq, body)
