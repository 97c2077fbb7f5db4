"""Authenticated frames: a round trip, any changed byte rejected, replays rejected, restarts accepted."""

import hashlib
import hmac
import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.control.auth import (
    OVERHEAD,
    TAG_SIZE,
    FrameOpener,
    FrameSealer,
    ReplayWindow,
    seal,
    unseal,
)

KEY = bytes(range(32))


@given(st.integers(0, 255), st.integers(0, 255), st.integers(0, (1 << 48) - 1), st.binary(max_size=84))
def test_seal_round_trip_and_overhead(kind, sender, seq, body):
    payload = seal(KEY, 0x1234, kind, sender, seq, body)
    assert len(payload) == len(body) + OVERHEAD == len(body) + 16
    frame = unseal(KEY, 0x1234, payload)
    assert frame is not None and (frame.kind, frame.sender, frame.seq, frame.body) == (
        kind,
        sender,
        seq,
        body,
    )
    # an independent HMAC over team tag, header and body: the first 8 bytes are the tag
    expected = hmac.new(KEY, struct.pack("<H", 0x1234) + payload[:-TAG_SIZE], hashlib.sha256).digest()[:8]
    assert payload[-TAG_SIZE:] == expected


@settings(max_examples=200)
@given(st.binary(min_size=1, max_size=60), st.data())
def test_any_changed_byte_another_key_or_team_is_rejected(body, data):
    payload = bytearray(seal(KEY, 7, 1, 2, 99, body))
    i = data.draw(st.integers(0, len(payload) - 1))
    payload[i] ^= data.draw(st.integers(1, 255))
    assert unseal(KEY, 7, bytes(payload)) is None
    good = seal(KEY, 7, 1, 2, 99, body)
    assert unseal(bytes(32), 7, good) is None and unseal(KEY, 8, good) is None


@given(st.lists(st.integers(0, 2000), max_size=200))
def test_replay_window_accepts_each_number_once(seqs):
    window = ReplayWindow(window=64)
    accepted = [s for s in seqs if window.accept(3, s)]
    assert len(accepted) == len(set(accepted))  # nothing accepted twice
    assert all(window.accept(3, s) is False for s in set(accepted))


def test_opener_counts_forged_replayed_malformed_and_own_frames():
    sealer = FrameSealer(KEY, 5, sender=1, first_seq=1_000)
    opener = FrameOpener(KEY, 5)
    frames = [sealer.seal(2, b"x" * i) for i in range(5)]
    assert [opener.check(f)[0] for f in frames] == ["ok"] * 5
    assert opener.check(frames[2])[0] == "replayed"
    assert opener.check(b"\x00" * 10)[0] == "malformed"
    assert opener.check(frames[0][:-1] + bytes([frames[0][-1] ^ 1]))[0] == "bad_tag"
    restarted = FrameSealer(KEY, 5, sender=1, first_seq=2_000)  # a later start: higher numbers
    assert opener.check(restarted.seal(2, b""))[0] == "ok"
    own = FrameOpener(KEY, 5)
    assert own.check(frames[4], own=1, own_seq=sealer.seq)[0] == "replayed"  # our own frame played back
    assert opener.counters.as_dict() == {"accepted": 6, "malformed": 1, "bad_tag": 1, "replayed": 1}


def test_a_sealer_counts_up_from_its_first_number_by_one_per_frame():
    """The module's replay rule: a sender starts its counter at the wall clock in ms and adds 1
    per frame, so a restart begins above every number used before; the counter is u48.
    Protects: a counter that starts elsewhere (a restart could then land on used numbers)."""
    sealer = FrameSealer(KEY, 5, sender=1, first_seq=1_000)
    assert sealer.seq == 1_000
    seqs = [unseal(KEY, 5, sealer.seal(2, b"")).seq for _ in range(3)]
    assert seqs == [1_001, 1_002, 1_003] and sealer.seq == 1_003
    wrapped = FrameSealer(KEY, 5, sender=1, first_seq=(1 << 48) + 7)
    assert wrapped.seq == 7 and unseal(KEY, 5, wrapped.seal(2, b"")).seq == 8
