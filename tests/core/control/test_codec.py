"""The binary message codec and the chunk reassembly: round trips and any-order delivery."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.control.codec import (
    CHUNK_HEADER,
    CodecError,
    Reassembler,
    body_size,
    chunk_body,
    decode_message,
    encode_chunks,
    encode_message,
    seq_delta,
    team_tag,
)
from commsnav.core.control.messages import NeighbourMessage

F32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


@st.composite
def messages(draw, n=None, k=None):
    n = draw(st.integers(1, 12)) if n is None else n
    k = draw(st.integers(1, 4)) if k is None else k
    sender = draw(st.integers(0, n - 1))
    t = draw(st.floats(0.0, 1e6, allow_nan=False))
    pos = np.array(draw(st.lists(F32, min_size=2, max_size=2)), dtype=np.float64)
    lam = np.array(draw(st.lists(F32, min_size=k, max_size=k)), dtype=np.float64)
    alpha = np.array(draw(st.lists(F32, min_size=n * k, max_size=n * k)), dtype=np.float64).reshape(n, k)
    return NeighbourMessage(sender, t, pos, lam, alpha)


def same(a: NeighbourMessage, b: NeighbourMessage) -> bool:
    return (a.sender == b.sender and a.t == b.t and np.array_equal(a.position, b.position)
            and np.array_equal(a.lam, b.lam) and np.array_equal(a.alpha, b.alpha))


@given(messages())
def test_round_trip_is_exact_for_float32_values(msg):
    body = encode_message(msg)
    assert len(body) == body_size(*msg.alpha.shape)
    assert same(decode_message(msg.sender, body), msg)


def test_five_robots_one_flow_fit_one_payload():
    msg = NeighbourMessage(2, 12.5, np.array([1.0, 2.0]), np.array([0.25]), np.full((5, 1), 0.125))
    chunks = encode_chunks(msg, seq=7, team=0xBEEF)
    assert len(chunks) == 1 and len(chunks[0]) == CHUNK_HEADER.size + 42 == 50


@settings(max_examples=60, deadline=None)
@given(
    messages(), st.integers(0, 0xFFFF), st.integers(20, 100), st.randoms(use_true_random=False),
    st.integers(0, 3),
)
def test_reassembly_in_any_order_with_duplicates(msg, seq, max_payload, rnd, copies):
    team = 0x1234
    chunks = encode_chunks(msg, seq, team, max_payload)
    assert all(len(c) <= max_payload for c in chunks)
    stream = chunks + [rnd.choice(chunks) for _ in range(copies * len(chunks))]
    rnd.shuffle(stream)
    r = Reassembler(team)
    done = [out for c in stream if (out := r.push(c, now=0.0)) is not None]
    assert len(done) == 1  # delivered exactly once, duplicates ignored
    sender, got_seq, body = done[0]
    assert (sender, got_seq) == (msg.sender, seq)
    assert same(decode_message(sender, body), msg)
    assert r.pending() == 0


@settings(max_examples=40, deadline=None)
@given(st.lists(messages(n=4, k=2), min_size=2, max_size=6), st.randoms(use_true_random=False))
def test_interleaved_senders_and_sequences(msgs, rnd):
    stream = []
    for seq, msg in enumerate(msgs):
        stream += encode_chunks(msg, seq, team=1, max_payload=24)
    rnd.shuffle(stream)
    r = Reassembler(team=1, window=16)
    out = {(s, q): decode_message(s, b) for c in stream if (d := r.push(c, 0.0)) for s, q, b in [d]}
    assert set(out) == {(m.sender, q) for q, m in enumerate(msgs)}
    for q, m in enumerate(msgs):
        assert same(out[(m.sender, q)], m)


@given(st.binary(max_size=120))
def test_garbage_never_raises(data):
    r = Reassembler(team=7)
    out = r.push(data, 0.0)
    assert out is None or isinstance(out, tuple)
    assert r.stats.chunks == 1


def test_incomplete_sequences_are_dropped_when_stale():
    msg = NeighbourMessage(1, 0.0, np.zeros(2), np.zeros(2), np.zeros((12, 2)))
    r = Reassembler(team=5, window=4, max_age=1.0)
    first = encode_chunks(msg, 10, 5, max_payload=40)
    assert len(first) > 2
    r.push(first[0], 0.0)
    assert r.pending() == 1
    for seq in range(11, 16):  # newer complete messages push seq 10 out of the window
        for c in encode_chunks(msg, seq, 5, max_payload=40):
            r.push(c, 0.1)
    assert r.pending() == 0 and r.stats.stale == 1
    assert all(r.push(c, 0.2) is None for c in first[1:])  # too late to complete
    assert r.pending() == 0 and r.stats.stale == 1 + len(first) - 1
    r.push(encode_chunks(msg, 20, 5, max_payload=40)[0], 0.3)
    r.expire(2.0)  # and partial messages time out
    assert r.pending() == 0 and r.stats.stale == len(first) + 1


def test_foreign_team_version_and_restart():
    msg = NeighbourMessage(0, 1.0, np.zeros(2), np.zeros(1), np.zeros((3, 1)))
    r = Reassembler(team=team_tag("abcd99"))
    assert r.team == 0xABCD
    assert r.push(encode_chunks(msg, 1, team=0x1111)[0], 0.0) is None and r.stats.rejected == 1
    chunk = bytearray(encode_chunks(msg, 1, team=0xABCD)[0])
    chunk[0] = 9
    assert r.push(bytes(chunk), 0.0) is None and r.stats.rejected == 2
    assert r.push(encode_chunks(msg, 500, 0xABCD)[0], 0.0) is not None
    assert r.push(encode_chunks(msg, 500, 0xABCD)[0], 0.0) is None  # duplicate
    assert r.push(encode_chunks(msg, 3, 0xABCD)[0], 0.5) is None  # far behind: a stale chunk
    assert r.push(encode_chunks(msg, 3, 0xABCD)[0], 2.0) is not None  # after a silence: a restart


def test_sequence_numbers_wrap():
    assert seq_delta(2, 0xFFFE) == 4 and seq_delta(0xFFFE, 2) == -4
    msg = NeighbourMessage(0, 1.0, np.zeros(2), np.zeros(1), np.zeros((3, 1)))
    r = Reassembler(team=1)
    got = [r.push(encode_chunks(msg, s & 0xFFFF, 1)[0], 0.0) for s in range(0xFFFC, 0x10004)]
    assert all(g is not None for g in got)


def test_bad_shapes_are_refused():
    with pytest.raises(CodecError):
        encode_message(NeighbourMessage(0, 0.0, np.zeros(2), np.zeros(2), np.zeros((3, 1))))
    body = encode_message(NeighbourMessage(0, 0.0, np.zeros(2), np.zeros(1), np.zeros((3, 1))))
    with pytest.raises(CodecError):
        decode_message(0, body, n=4, k=1)
    with pytest.raises(CodecError):
        decode_message(0, body[:-1])
    with pytest.raises(CodecError):
        chunk_body(body, 0, 0, 0, max_payload=CHUNK_HEADER.size)


# -- the centralized system's coordination bodies -------------------------------------------------

from commsnav.core.control.codec import decode_body, encode_body  # noqa: E402
from commsnav.core.control.messages import CoordinatorCommand, PositionReport  # noqa: E402


@given(st.integers(0, 255), st.floats(0.0, 1e6, allow_nan=False), F32, F32)
def test_position_report_round_trip(robot, t, x, y):
    report = PositionReport(robot, t, np.array([x, y]))
    body = encode_body(report)
    assert len(body) == 19
    back = decode_body(robot, body)
    assert isinstance(back, PositionReport) and back.robot == robot and back.t == t
    np.testing.assert_array_equal(back.position, [x, y])


@given(st.integers(1, 20), st.integers(1, 4), st.integers(0, 0xFFFF), st.data())
def test_coordinator_command_round_trip(n, k, waypoint, data):
    alpha = np.array(data.draw(st.lists(F32, min_size=n * k, max_size=n * k))).reshape(n, k)
    target, previous = (np.array(data.draw(st.lists(F32, min_size=2, max_size=2))) for _ in range(2))
    cmd = CoordinatorCommand(data.draw(st.integers(0, n - 1)), waypoint, target, previous, alpha)
    body = encode_body(cmd)
    assert len(body) == 23 + 4 * n * k
    back = decode_body(0, body, n, k)
    assert isinstance(back, CoordinatorCommand) and (back.robot, back.waypoint) == (cmd.robot, waypoint)
    for a, b in ((back.target, target), (back.previous, previous), (back.alpha, alpha)):
        np.testing.assert_array_equal(a, b)


def test_neighbour_messages_keep_their_format_and_bad_bodies_are_refused():
    msg = NeighbourMessage(2, 12.5, np.array([1.0, 2.0]), np.array([0.25]), np.full((5, 1), 0.125))
    assert encode_body(msg) == encode_message(msg) and same(decode_body(2, encode_body(msg)), msg)
    cmd = encode_body(CoordinatorCommand(1, 2, np.zeros(2), np.zeros(2), np.zeros((5, 1))))
    report = encode_body(PositionReport(1, 0.0, np.zeros(2)))
    for bad in (cmd[:-1], cmd + b"\0", bytes([0, 9]) + cmd[2:], report[:-2]):
        with pytest.raises(CodecError):
            decode_body(0, bad, 5, 1)
    with pytest.raises(CodecError):
        decode_body(0, cmd, 4, 1)  # another team's shape


def test_a_receiver_that_expects_the_teams_shape_decodes_it_and_refuses_others():
    """Protects: the expected-shape check inverted for K (a matching message refused)."""
    msg = NeighbourMessage(1, 2.0, np.array([1.0, 2.0]), np.array([0.5, 0.25]), np.zeros((3, 2)))
    body = encode_message(msg)
    assert same(decode_message(1, body, n=3, k=2), msg)
    assert same(decode_body(1, body, 3, 2), msg)
    for n, k in ((3, 1), (3, 3), (2, 2)):
        with pytest.raises(CodecError, match="expected N"):
            decode_message(1, body, n=n, k=k)


def test_a_body_shorter_than_its_header_is_a_codec_error():
    """Protects: a truncated body reaching struct.unpack (a struct.error the radio's receive
    loop does not catch) instead of a CodecError."""
    body = encode_message(NeighbourMessage(0, 0.0, np.zeros(2), np.zeros(1), np.zeros((3, 1))))
    for size in range(1, 10):
        with pytest.raises(CodecError, match="shorter than its header"):
            decode_message(0, body[:size])


def test_a_late_chunk_is_stale_also_late_in_a_mission():
    """A chunk far behind the newest, from a sender heard 0.5 s ago, is a late chunk (not a
    restart) at any mission time. Protects: the silence measured as now + heard."""
    msg = NeighbourMessage(0, 1.0, np.zeros(2), np.zeros(1), np.zeros((3, 1)))
    r = Reassembler(team=1, window=8, max_age=1.0)
    assert r.push(encode_chunks(msg, 500, 1)[0], 100.0) is not None
    assert r.push(encode_chunks(msg, 3, 1)[0], 100.5) is None and r.stats.stale == 1
    assert r.push(encode_chunks(msg, 3, 1)[0], 102.0) is not None  # 1.5 s of silence: restart


def test_bad_indices_and_sizes_are_codec_errors_that_say_what_was_expected():
    """Protects: an index outside 0..255 reaching struct.pack (a struct.error, not a CodecError)
    and an error that names the wrong expected size."""
    for robot in (-1, 256):
        with pytest.raises(CodecError, match="robot"):
            encode_body(PositionReport(robot, 0.0, np.zeros(2)))
        with pytest.raises(CodecError, match="robot"):
            encode_body(CoordinatorCommand(robot, 0, np.zeros(2), np.zeros(2), np.zeros((3, 2))))
    cmd = encode_body(CoordinatorCommand(1, 2, np.zeros(2), np.zeros(2), np.zeros((3, 2))))
    assert len(cmd) == 23 + 4 * 3 * 2
    with pytest.raises(CodecError, match=f"command of {len(cmd) - 1} bytes, expected {len(cmd)}"):
        decode_body(0, cmd[:-1])
