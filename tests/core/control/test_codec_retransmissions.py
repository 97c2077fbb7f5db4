"""The reassembler delivers every message once: a retransmitted chunk of a message already
delivered is a duplicate, also after newer messages of its sender have arrived (the deliveries
are collected in a list, so a repeat is seen)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.control.codec import Reassembler, chunk_body

TEAM = 0x1234
PAYLOAD = 40  # small payloads: several chunks per message


def _chunks(sender: int, seq: int) -> list[bytes]:
    body = bytes([sender, seq & 0xFF]) * 30
    return chunk_body(body, sender, seq, TEAM, PAYLOAD)


def test_a_retransmission_after_a_newer_message_is_not_delivered_again():
    r = Reassembler(TEAM, window=8)
    delivered = []
    for seq in (5, 6):
        for c in _chunks(3, seq):
            out = r.push(c, 0.0)
            if out:
                delivered.append(out[:2])
    assert delivered == [(3, 5), (3, 6)]
    again = [r.push(c, 0.01) for c in _chunks(3, 5)]  # the sender missed our ack and sends 5 again
    assert again == [None] * len(again)
    assert r.stats.duplicates == len(again)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2), st.integers(0, 6), st.integers(0, 5)), min_size=1, max_size=120))
def test_every_message_is_delivered_at_most_once(pushes):
    """Chunks of messages 0..6 of three senders, in any order and repeated: no repeat delivery."""
    r = Reassembler(TEAM, window=8, max_age=10.0)
    delivered: list[tuple[int, int]] = []
    for step, (sender, seq, index) in enumerate(pushes):
        chunks = _chunks(sender, seq)
        out = r.push(chunks[index % len(chunks)], step * 1e-3)
        if out is not None:
            assert out[2] == bytes([sender, seq]) * 30
            delivered.append((out[0], out[1]))
    assert len(delivered) == len(set(delivered))
