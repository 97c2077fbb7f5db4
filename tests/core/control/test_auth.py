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


def replay_oracle(window: int, seqs: list[int]) -> list[bool]:
    """RFC 4303's rule written with a set: a number is new if never accepted and above
    ``newest - window`` (any number above the newest is new)."""
    seen: set[int] = set()
    out = []
    for s in seqs:
        ok = not seen or (s not in seen and s > max(seen) - window)
        if ok:
            seen.add(s)
        out.append(ok)
    return out


@settings(max_examples=300, deadline=None)
@given(st.sampled_from([1, 2, 3, 5, 8, 64]), st.lists(st.integers(0, 300), max_size=120))
def test_replay_window_decides_exactly_as_the_rfc_4303_rule(window, seqs):
    """Not only "nothing twice": a late frame inside the window that was never seen is accepted,
    one at or beyond the window's edge is refused (a window that refuses too much drops the
    team's out-of-order control frames; one that accepts too much lets replays through)."""
    replay = ReplayWindow(window=window)
    assert [replay.accept(3, s) for s in seqs] == replay_oracle(window, seqs)


def test_replay_window_edges_by_hand():
    replay = ReplayWindow(window=8)
    assert [replay.accept(1, s) for s in (100, 95, 93, 92, 95, 109, 101, 102, 108, 109)] == [
        True, True, True, False, False, True, False, True, True, False]
    assert replay.accept(2, 95)  # another sender has its own window
    # an old bit shifted past the window's edge is forgotten, never folded onto a fresh number
    folded = ReplayWindow(window=8)
    assert [folded.accept(1, s) for s in (100, 95, 104, 103, 102)] == [True] * 5


def test_own_frames_played_back_are_replays_and_others_numbers_are_their_own():
    """The own-frame rule applies to frames in this robot's name numbered at most its last
    number, and only to those: another robot's frame with a low number is fresh."""
    mine = FrameSealer(KEY, 5, sender=1, first_seq=1_000)
    old = [mine.seal(2, b"a") for _ in range(3)]  # 1001, 1002, 1003
    opener = FrameOpener(KEY, 5)
    assert opener.check(old[0], own=1, own_seq=mine.seq)[0] == "replayed"  # below the last
    other = FrameSealer(KEY, 5, sender=2, first_seq=10)
    assert opener.check(other.seal(2, b"b"), own=1, own_seq=mine.seq)[0] == "ok"
    newer = FrameSealer(KEY, 5, sender=1, first_seq=5_000)  # our id, numbers we never used
    assert opener.check(newer.seal(2, b"c"), own=1, own_seq=mine.seq)[0] == "ok"


def test_team_tags_are_u16_and_every_tag_is_its_own():
    """Teams whose tags differ in one bit, or 0xFFFF and 0, cannot open each other's frames."""
    for a, b in ((6, 7), (0xFFFF, 0), (0xFFFE, 0xFFFF)):
        frame = FrameSealer(KEY, a, sender=1, first_seq=1).seal(2, b"x")
        assert FrameOpener(KEY, b).check(frame)[0] == "bad_tag"
        assert FrameOpener(KEY, a).check(frame)[0] == "ok"
    assert FrameOpener(KEY, 0x10007).check(FrameSealer(KEY, 7, 1, 1).seal(2, b""))[0] == "ok"


def test_keys_of_any_other_size_are_refused():
    import pytest

    from commsnav.core.control.auth import KEY_SIZE, AuthError, check_key

    for size in (0, KEY_SIZE - 1, KEY_SIZE + 1, 2 * KEY_SIZE):
        with pytest.raises(AuthError, match=f"{KEY_SIZE} bytes"):
            check_key(bytes(size))
    assert check_key(KEY) == KEY


def test_a_sealer_wraps_from_the_last_u48_number_to_zero_and_frames_are_frozen():
    import dataclasses

    import pytest

    top = FrameSealer(KEY, 5, sender=1, first_seq=(1 << 48) - 3)
    assert [unseal(KEY, 5, top.seal(2, b"")).seq for _ in range(3)] == [(1 << 48) - 2, (1 << 48) - 1, 0]
    frame = unseal(KEY, 5, top.seal(2, b"z"))
    with pytest.raises(dataclasses.FrozenInstanceError):
        frame.seq = 0  # type: ignore[misc]
