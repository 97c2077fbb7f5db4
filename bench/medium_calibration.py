"""The medium's saturated chains against Digi's DigiMesh 2.4 throughput, before and after.

    .venv/bin/python bench/medium_calibration.py [--duration 30] [--seed 0]

Digi (XBee/XBee-PRO DigiMesh 2.4 user guide 90000991, "DigiMesh throughput": 73-byte payloads,
115.2 kb/s serial, low interference) measures 27.0 kb/s over one hop, 10.9 kb/s over 3 and
5.78 kb/s over 6: 0.40 and 0.21 of one hop; the acceptance bands of docs/reproduction.md are
[0.34, 0.46] at 3 hops and [0.17, 0.25] at 6. For 1-6 hop chains on the bundled corner radio
(M1 channel, L0 -45 dBm, no walls) it prints the saturated throughput (kb/s of 73-byte
payloads, and the share of one hop) of this tree's medium (``after``, through
``commsnav.core.sim.layout.run_layout``) and of the slotted medium of the ``main`` branch
(``before``, loaded from git by ``bench/old_medium.py``), in three layouts:

* ``in range``: 1.5 m hops, every radio decodes every other; default CCA threshold (-44 dBm,
  which at these distances senses only the nearest neighbour);
* ``in range, CS``: the same with carrier sense over the whole chain (-75 dBm);
* ``spatial reuse``: 8 m hops, a radio decodes only its neighbours (default CCA).

Streams at 10 and 25 frames/s need the flow ledger's finite sources (``loads`` of
``run_layout``); until this tree has them those columns say so.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from old_medium import load  # noqa: E402

from commsnav.core.channel import FinkChannel  # noqa: E402
from commsnav.core.mission.world_spec import MediumSpec  # noqa: E402
from commsnav.core.sim.layout import PACKET_RATE, routing, run_layout, static_links  # noqa: E402

DIGI_KBPS = {1: 27.0, 3: 10.9, 6: 5.78}
BANDS = {3: (0.34, 0.46), 6: (0.17, 0.25)}
PAYLOAD = 73
LAYOUTS = {
    "in range": (1.5, MediumSpec()),
    "in range, CS": (1.5, MediumSpec(carrier_sense_dbm=-75.0)),
    "spatial reuse": (8.0, MediumSpec()),
}


def kbps(fps: float) -> float:
    return fps * PAYLOAD * 8 / 1000.0


def after(hops: int, spacing: float, spec: MediumSpec, duration: float, seed: int,
          load: float | None = None) -> float | None:
    """Delivered frames per second of this medium's chain (None: loads not available)."""
    x = [[spacing * i, 0.0] for i in range(hops + 1)]
    try:
        r = run_layout(x, CHANNEL, [list(range(hops + 1))], medium=spec, duration=duration, seed=seed,
                       payload_bytes=[PAYLOAD], loads=[load])
    except ValueError:
        return None
    return float(r.delivered_fps[0])


def before(hops: int, spacing: float, spec: MediumSpec, duration: float, seed: int) -> float:
    """Delivered frames per second of main's slotted medium (its slot is one frame time)."""
    shared, config = load()
    x = np.array([[spacing * i, 0.0] for i in range(hops + 1)])
    cfg = config.from_spec(spec, CHANNEL.noise_dbm, PACKET_RATE)
    m = shared(hops + 1, [(0, hops)], 200, cfg, np.random.default_rng(seed), CHANNEL.mean_at_sinr,
               lambda *a: None)
    m.set_links(static_links(CHANNEL, x))
    alpha, alive = routing(hops + 1, [list(range(hops + 1))]), np.ones(hops + 1, dtype=np.bool_)
    slots = round(duration * PACKET_RATE)
    got = sum(int(m.advance(alpha, alive, 3, s / PACKET_RATE)[0]) for s in range(0, slots, 3))
    return got / duration


CHANNEL = FinkChannel(l0_dbm=-45.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(f"## saturated chains, {PAYLOAD}-byte payloads, {args.duration:.0f} simulated s, seed {args.seed}")
    print("share = delivered / one hop of the same medium and layout; "
          "Digi: 1.00 / 0.40 / 0.21 at 1 / 3 / 6 hops")
    print(f"{'layout':<15} {'hops':>4} {'before kb/s':>12} {'share':>6} {'after kb/s':>11} {'share':>6} "
          f"{'Digi kb/s':>10} {'band':>13} {'after@10fps':>12} {'after@25fps':>12}")
    for name, (spacing, spec) in LAYOUTS.items():
        one_b = one_a = 1.0
        for hops in range(1, 7):
            b = before(hops, spacing, spec, args.duration, args.seed)
            a = after(hops, spacing, spec, args.duration, args.seed) or 0.0
            if hops == 1:
                one_b, one_a = b, a
            digi = f"{DIGI_KBPS[hops]:.2f}" if hops in DIGI_KBPS else "-"
            lo, hi = BANDS.get(hops, (None, None))
            band = "-" if lo is None else f"[{lo}, {hi}] " + ("in" if lo <= a / one_a <= hi else "OUT")
            streams = []
            for load_fps in (10.0, 25.0):
                got = after(hops, spacing, spec, args.duration, args.seed, load_fps)
                streams.append("needs loads" if got is None else f"{got / load_fps:.2f}")
            print(f"{name:<15} {hops:>4} {kbps(b):>12.2f} {b / one_b:>6.2f} "
                  f"{kbps(a):>11.2f} {a / one_a:>6.2f} "
                  f"{digi:>10} {band:>13} {streams[0]:>12} {streams[1]:>12}")


if __name__ == "__main__":
    main()
