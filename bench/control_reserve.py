"""The control reserve: the air the hybrid's neighbour messages take, and what a data link loses.

    .venv/bin/python bench/control_reserve.py [--duration 20] [--seed 0]

N robots (5, 10, 20) stand on a grid of 3 m (all within decoding range of each other on the
bundled corner radio: M1 channel, L0 -45 dBm, no walls). Each broadcasts its neighbour message
(the codec's encoding of a message of N robots and one flow, cut into frames of the medium's
``max_payload``) every round: 10 Hz (the paper's rate, ``controller.rate_hz``) and, for
comparison, 5 Hz. Robot 0 sends a saturated data flow to robot 1, 3 m away. Printed, per N
and rate: the message's bytes and frames, the air the broadcasts hold (frames sent x their
airtime over the duration, summed: above 1 when frames overlap), the share of broadcast
frames every other robot
decoded, and the data link's delivered frames per second against the same link with no
broadcasts (its loss), and its loss when robots 0 and 1 stay silent (what the others'
broadcasts cost it on the air; the rest is the data sender's own pipeline spent on its own
messages). Each row is one run of ``commsnav.core.sim.layout.run_layout``;
default medium (CCA -44 dBm), and with carrier sense over the team (-75 dBm).
"""

from __future__ import annotations

import argparse

import numpy as np

from commsnav.core.channel import FinkChannel
from commsnav.core.control import codec
from commsnav.core.control.messages import NeighbourMessage
from commsnav.core.mission.world_spec import MediumSpec
from commsnav.core.sim.layout import Broadcaster, run_layout

CHANNEL = FinkChannel(l0_dbm=-45.0)


def grid(n: int, step: float = 3.0) -> np.ndarray:
    cols = int(np.ceil(np.sqrt(n)))
    return np.array([[step * (i % cols), step * (i // cols)] for i in range(n)], dtype=np.float64)


def message_frames(n: int, k: int, max_payload: int) -> tuple[int, tuple[int, ...]]:
    """(bytes of the encoded message, payload bytes of each of its frames) of a neighbour message."""
    body = codec.encode_body(NeighbourMessage(0, 0.5, np.zeros(2), np.zeros(k), np.full((n, k), 0.5)))
    chunks = codec.chunk_body(body, 0, 0, 0xBEEF, max_payload)
    return len(body), tuple(len(c) for c in chunks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(f"## neighbour messages of N robots beside one saturated 3 m data link, {args.duration:.0f} s")
    print(f"{'medium':<10} {'N':>3} {'Hz':>4} {'msg B':>6} {'frames':>6} {'air (sum)':>9} {'decoded':>8} "
          f"{'data fps':>9} {'alone fps':>9} {'data loss':>9} {'loss, 0-1 silent':>16}")
    for label, spec in (("CCA -44", MediumSpec()), ("CCA -75", MediumSpec(carrier_sense_dbm=-75.0))):
        for n in (5, 10, 20):
            x = grid(n)
            alone = run_layout(x, CHANNEL, [[0, 1]], medium=spec, duration=args.duration, seed=args.seed)
            size, chunks = message_frames(n, 1, spec.max_payload)
            frames, frame_air = len(chunks), sum(spec.frame_overhead + c for c in chunks) * 8 / spec.bitrate
            for hz in (10.0, 5.0):
                casts = [Broadcaster(i, chunks, hz) for i in range(n)]
                r = run_layout(x, CHANNEL, [[0, 1]], medium=spec, broadcasters=casts, duration=args.duration,
                               seed=args.seed)
                sent = int(r.counters.control_slots.sum())
                air = sent / frames * frame_air / r.seconds
                decoded = r.broadcasts_heard.sum() / max(1, sent * (n - 1))
                data, lone = r.delivered_fps[0], alone.delivered_fps[0]
                others = run_layout(x, CHANNEL, [[0, 1]], medium=spec, broadcasters=casts[2:],
                                    duration=args.duration, seed=args.seed).delivered_fps[0]
                print(f"{label:<10} {n:>3} {hz:>4.0f} {size:>6} {frames:>6} {air:>9.3f} {decoded:>8.2f} "
                      f"{data:>9.1f} {lone:>9.1f} {1 - data / lone:>9.2f} {1 - others / lone:>16.2f}")


if __name__ == "__main__":
    main()
