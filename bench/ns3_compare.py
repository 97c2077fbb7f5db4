"""Our shared medium against ns-3's LR-WPAN reference, layout by layout.

    .venv/bin/python bench/ns3_compare.py [--duration 20] [--seeds 3] [--only NAME ...]

Rebuilds every layout of the ns-3 fixture (``tests/data/ns3/reference.json``,
docs/ns3-reference.md) in our medium through ``commsnav.core.sim.layout.run_layout``: the same
positions, routes, loads, payloads and broadcasts, every link at the fixture's received power
over the fixture's noise floor, the CCA threshold, frame overhead, retries and queue size
mapped from the fixture's ``phy`` and ``mac`` sections (docs/channel.md, "Against ns-3", says
every mapping and why). Each layout runs twice: with ``pipeline`` 0 (ns-3 has no XBee
pipeline) and with the default pipeline (the XBee's own 16.57 ms a frame). Prints markdown
tables: ns-3's delivered frames/s and shares beside ours and their ratio, the saturated chains
as a share of one hop, and every compared figure against its tolerance (``TOLERANCES``, the
rules of docs/channel.md). Needs no ns-3: the fixture is read as committed.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.special import erf

from commsnav.core.arrays import FloatArray
from commsnav.core.mission.world_spec import MediumSpec
from commsnav.core.sim.layout import Broadcaster, run_layout

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "tests" / "data" / "ns3" / "reference.json"
PHY_HEADER_BYTES = 6  # 802.15.4 SHR (preamble 4, SFD 1) and PHR 1
DISTANCE_TOL = 1e-6  # m: two pairs at the same distance within this are one entry
POWER_TOL = 0.01  # dB: the fixture's powers of pairs at one distance agree within this
DEFAULT_PIPELINE = MediumSpec().pipeline

# docs/channel.md, "Against ns-3", the tolerances (written before the comparison was run)
SAT_HOP_RATIO = (1.08, 1.18)  # clear hop saturated: ours / ns-3 delivered frames/s
HOP_STREAM_SHARE = 0.02  # clear hop at 10 / 25 frames/s: |share difference|
CHAIN_STREAM_SHARE = 0.03  # chains of 2-6 hops at 10 / 25 frames/s
CHAIN_SAT_OF_HOP = 0.06  # saturated chains: |difference| of "of 1 hop"
CONTEND_RATIO = (1.00, 1.30)  # contenders2_sat, exposed_terminal_sat: ours / ns-3 per flow
HIDDEN_RATIO = (0.90, 1.40)  # hidden_terminal_sat
PAIR_STREAM_SHARE = 0.02  # contenders, hidden, exposed at 25 frames/s
BROADCAST_DATA_RATIO = (1.00, 1.30)  # broadcast5_*: the data flow, ours / ns-3
BROADCAST_HEARD = 0.10  # broadcast5_*: |heard share difference|


@dataclass(frozen=True)
class FixtureChannel:
    """A link budget (``commsnav.core.channel.LinkBudget``) whose powers are the fixture's.

    ns-3's loss depends on distance only, so a layout's power matrix is a table of received
    power by pair distance; :meth:`snr_db` looks every distance up in that table and refuses
    one the table does not hold (no propagation model of ours in between). Decoding uses our
    medium's own reception curve, the M1 rate ``erf(sqrt(SINR))`` (docs/channel.md).

    Attributes:
        distances: (P,) sorted pair distances of the layout, m.
        powers_dbm: (P,) the fixture's received power at each distance, dBm.
        noise_dbm: the fixture's noise floor, dBm.
    """

    distances: FloatArray
    powers_dbm: FloatArray
    noise_dbm: float
    walls: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))
    wall_weights: FloatArray = field(default_factory=lambda: np.zeros(0))

    def snr_db(
        self, distance: FloatArray, walls_crossed: FloatArray, extra_loss_db: FloatArray | float = 0.0
    ) -> FloatArray:
        """The fixture's received power at each distance over the noise floor, dB (0 m: -inf)."""
        d = np.asarray(distance, dtype=np.float64)
        out = np.full(d.shape, -np.inf)
        pos = d > DISTANCE_TOL
        idx = np.clip(np.searchsorted(self.distances, d[pos]), 0, self.distances.size - 1)
        near = np.where(np.abs(self.distances[idx] - d[pos]) <= DISTANCE_TOL, idx, idx - 1)
        near = np.clip(near, 0, self.distances.size - 1)
        if np.any(np.abs(self.distances[near] - d[pos]) > DISTANCE_TOL):
            raise ValueError(f"a distance the fixture does not list: {d[pos]}")
        out[pos] = self.powers_dbm[near] - self.noise_dbm - extra_loss_db
        return np.asarray(out, dtype=np.float64)

    def mean_at_sinr(self, sinr: FloatArray) -> FloatArray:
        """Our medium's reception curve, ``erf(sqrt(SINR))``."""
        return np.asarray(erf(np.sqrt(np.maximum(sinr, 0.0))), dtype=np.float64)

    def rate_of(
        self, distance: FloatArray, walls_crossed: FloatArray, extra_loss_db: FloatArray | float = 0.0
    ) -> tuple[FloatArray, FloatArray]:
        """Mean success of a lone frame at the fixture's power, and no variance (no fading)."""
        with np.errstate(over="ignore"):
            snr = 10.0 ** (self.snr_db(distance, walls_crossed, extra_loss_db) / 10.0)
        mean = self.mean_at_sinr(snr)
        return mean, np.zeros_like(mean)


def load_fixture(path: Path = FIXTURE) -> dict[str, Any]:
    """The ns-3 fixture as committed."""
    with path.open() as fh:
        data: dict[str, Any] = json.load(fh)
    return data


def fixture_channel(fixture: dict[str, Any], layout: dict[str, Any]) -> FixtureChannel:
    """The layout's power table (distance -> dBm) from the fixture's matrix.

    Raises:
        ValueError: if two pairs at the same distance differ by more than ``POWER_TOL`` dB.
    """
    x = np.asarray(layout["positions"], dtype=np.float64)
    power = fixture["propagation"]["rx_power_dbm"][layout["name"]]
    pairs: list[tuple[float, float]] = []
    for i in range(len(x)):
        for j in range(len(x)):
            if i != j:
                pairs.append((float(np.linalg.norm(x[i] - x[j])), float(power[i][j])))
    pairs.sort()
    dist: list[float] = []
    dbm: list[float] = []
    for d, p in pairs:
        if dist and d - dist[-1] <= DISTANCE_TOL:
            if abs(p - dbm[-1]) > POWER_TOL:
                raise ValueError(f"{layout['name']}: {p} and {dbm[-1]} dBm at {d} m")
            continue
        dist.append(d)
        dbm.append(p)
    return FixtureChannel(np.array(dist), np.array(dbm), float(fixture["phy"]["noise_floor_dbm"]))


def medium_spec(fixture: dict[str, Any], pipeline: float) -> MediumSpec:
    """Our medium's constants mapped from the fixture's phy and mac sections."""
    phy, mac = fixture["phy"], fixture["mac"]
    retries = re.search(r"macMaxFrameRetries (\d+)", mac["unicast"])
    if retries is None:
        raise ValueError(f"no macMaxFrameRetries in {mac['unicast']!r}")
    return MediumSpec(
        carrier_sense_dbm=float(phy["rx_sensitivity_dbm"]) + 10.0,  # ns-3's energy CCA threshold
        frame_overhead=PHY_HEADER_BYTES + int(mac["mac_header_bytes"]) + int(mac["fcs_bytes"]),
        mac_retries=int(retries.group(1)),
        bitrate=float(phy["bitrate_bps"]),
        pipeline=pipeline,
    )


@dataclass(frozen=True)
class Ours:
    """What our medium did on one fixture layout, over seeds.

    Attributes:
        delivered_fps: (K,) delivered frames per second of every flow, mean over seeds.
        share: (K,) delivered over decided frames (delivered + dropped) of every flow.
        heard: mean share of the broadcasts every other radio decoded (None without broadcasts).
    """

    delivered_fps: FloatArray
    share: FloatArray
    heard: float | None


def run_ours(
    fixture: dict[str, Any], layout: dict[str, Any], *, pipeline: float, duration: float, seeds: Sequence[int]
) -> Ours:
    """Run one fixture layout in our medium for every seed (module docstring)."""
    channel = fixture_channel(fixture, layout)
    spec = medium_spec(fixture, pipeline)
    routes = [f["route"] for f in layout["flows"]]
    loads = [None if f["load_fps"] == "saturate" else float(f["load_fps"]) for f in layout["flows"]]
    payloads = [int(f["payload_bytes"]) for f in layout["flows"]]
    casts = [
        Broadcaster(int(b["node"]), (int(b["payload_bytes"]),), float(b["hz"])) for b in layout["broadcasts"]
    ]
    n = len(layout["positions"])
    fps, decided, delivered = np.zeros(len(routes)), np.zeros(len(routes)), np.zeros(len(routes))
    sent = heard = 0
    for seed in seeds:
        r = run_layout(
            np.asarray(layout["positions"], dtype=np.float64),
            channel,
            routes,
            medium=spec,
            broadcasters=casts,
            duration=duration,
            seed=seed,
            payload_bytes=payloads,
            loads=loads,
            queue_cap=int(fixture["mac"]["tx_queue_frames"]),
        )
        fps += r.delivered_fps
        delivered += r.delivered
        decided += r.delivered + r.dropped
        sent += r.broadcasts_sent
        heard += int(r.broadcasts_heard.sum())
    share = np.divide(delivered, decided, out=np.full(len(routes), math.nan), where=decided > 0)
    return Ours(fps / len(seeds), share, heard / (sent * (n - 1)) if sent else None)


def ns3_heard(layout: dict[str, Any]) -> float | None:
    """ns-3's heard share, mean over the layout's broadcasts (None without broadcasts)."""
    casts = layout["results"].get("broadcasts") or []
    return float(np.mean([b["heard_share"]["mean"] for b in casts])) if casts else None


def layout_class(name: str) -> str:
    """The tolerance class of a fixture layout (docs/channel.md, "Against ns-3")."""
    if name.startswith("chain"):
        hops = int(name[5])
        if name.endswith("_sat"):
            return "hop_sat" if hops == 1 else "chain_sat"
        return "hop_stream" if hops == 1 else "chain_stream"
    if name.startswith("broadcast5"):
        return "broadcast"
    if name.endswith("_25fps"):
        return "pair_stream"
    return "hidden_sat" if name.startswith("hidden") else "contend_sat"


@dataclass(frozen=True)
class Check:
    """One compared figure against its tolerance."""

    layout: str
    what: str
    ns3: float
    ours: float
    band: str
    holds: bool


def _ratio_check(name: str, what: str, ns3: float, ours: float, band: tuple[float, float]) -> Check:
    ratio = ours / ns3
    return Check(
        name,
        what,
        ns3,
        ours,
        f"ratio {ratio:.3f} in [{band[0]:.2f}, {band[1]:.2f}]",
        band[0] <= ratio <= band[1],
    )


def _diff_check(name: str, what: str, ns3: float, ours: float, tol: float) -> Check:
    return Check(
        name, what, ns3, ours, f"difference {abs(ours - ns3):.3f} <= {tol:.2f}", abs(ours - ns3) <= tol
    )


def checks(
    fixture: dict[str, Any], layout: dict[str, Any], ours: Ours, one_hop: tuple[float, float] | None
) -> list[Check]:
    """Every figure of one layout the tolerances compare (``one_hop``: (ns-3, ours) saturated one-hop fps).

    Raises:
        ValueError: for a saturated chain without its one-hop figures.
    """
    name, cls = layout["name"], layout_class(layout["name"])
    res = layout["results"]["flows"]
    labels = ["->".join(str(v) for v in (f["route"][0], f["route"][-1])) for f in layout["flows"]]
    out: list[Check] = []
    if cls == "chain_sat":
        if one_hop is None:
            raise ValueError(f"{name} needs the saturated one-hop figures")
        out.append(
            _diff_check(
                name,
                "of 1 hop",
                res[0]["delivered_fps"]["mean"] / one_hop[0],
                float(ours.delivered_fps[0]) / one_hop[1],
                CHAIN_SAT_OF_HOP,
            )
        )
    bands = {
        "hop_sat": SAT_HOP_RATIO,
        "contend_sat": CONTEND_RATIO,
        "hidden_sat": HIDDEN_RATIO,
        "broadcast": BROADCAST_DATA_RATIO,
    }
    tols = {
        "hop_stream": HOP_STREAM_SHARE,
        "chain_stream": CHAIN_STREAM_SHARE,
        "pair_stream": PAIR_STREAM_SHARE,
    }
    for k, label in enumerate(labels):
        if cls in bands:
            out.append(
                _ratio_check(
                    name,
                    f"{label} fps",
                    res[k]["delivered_fps"]["mean"],
                    float(ours.delivered_fps[k]),
                    bands[cls],
                )
            )
        elif cls in tols:
            out.append(
                _diff_check(
                    name, f"{label} share", res[k]["delivered_share"]["mean"], float(ours.share[k]), tols[cls]
                )
            )
    heard = ns3_heard(layout)
    if cls == "broadcast" and heard is not None and ours.heard is not None:
        out.append(_diff_check(name, "heard share", heard, ours.heard, BROADCAST_HEARD))
    return out


def _one_hop_name(name: str) -> str:
    variant = "domain" if "_domain_" in name else "reuse"
    return f"chain1_{variant}_sat"


def _fmt(v: float | None, digits: int = 3) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--seeds", type=int, default=3, help="seeds 1..N per layout")
    ap.add_argument("--only", nargs="*", default=None, help="layout names (default all)")
    args = ap.parse_args(argv)
    fixture = load_fixture()
    layouts = {lay["name"]: lay for lay in fixture["layouts"]}
    names = list(layouts) if not args.only else args.only
    for name in names:  # a saturated chain is compared as a share of its own one hop
        if layout_class(name) == "chain_sat" and _one_hop_name(name) not in names:
            names.insert(0, _one_hop_name(name))
    seeds = list(range(1, args.seeds + 1))
    runs = {
        p: {n: run_ours(fixture, layouts[n], pipeline=p, duration=args.duration, seeds=seeds) for n in names}
        for p in (0.0, DEFAULT_PIPELINE)
    }
    print(
        f"Our medium ({args.duration:g} s, seeds {seeds[0]}-{seeds[-1]}) against ns-3 "
        f"({fixture['ns3_version']}, {len(layouts[names[0]]['seeds'])} seeds, 60 s). Shares: ns-3 delivered "
        "over offered; ours delivered over decided (delivered + dropped); a saturated flow's share "
        'here counts only frames that left the source (docs/channel.md). "pipe": the default pipeline '
        f"({DEFAULT_PIPELINE * 1e3:.2f} ms).\n"
    )
    print(
        "| layout | flow | load | ns-3 fps | ns-3 share | ours fps | ours share | ours/ns-3 fps "
        "| pipe: fps | pipe: share | pipe: ours/ns-3 fps |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in names:
        lay = layouts[name]
        for k, f in enumerate(lay["flows"]):
            res = lay["results"]["flows"][k]
            a, b = runs[0.0][name], runs[DEFAULT_PIPELINE][name]
            ns_fps = res["delivered_fps"]["mean"]
            print(
                f"| {name} | {f['route'][0]}->{f['route'][-1]} | {f['load_fps']} | {ns_fps:.1f} "
                f"| {_fmt(res['delivered_share']['mean'])} | {a.delivered_fps[k]:.1f} "
                f"| {_fmt(float(a.share[k]))} "
                f"| {a.delivered_fps[k] / ns_fps:.3f} | {b.delivered_fps[k]:.1f} | {_fmt(float(b.share[k]))} "
                f"| {b.delivered_fps[k] / ns_fps:.3f} |"
            )
        if ns3_heard(lay) is not None:
            print(
                f"| {name} | broadcasts heard | 10 Hz | - | {_fmt(ns3_heard(lay))} | - "
                f"| {_fmt(runs[0.0][name].heard)} | - | - | {_fmt(runs[DEFAULT_PIPELINE][name].heard)} | - |"
            )
    print("\nAgainst the tolerances (pipeline 0):\n")
    print("| layout | figure | ns-3 | ours | tolerance | holds |")
    print("|---|---|---|---|---|---|")
    failed = 0
    for name in names:
        one_hop = None
        if layout_class(name) == "chain_sat":
            hop = _one_hop_name(name)
            one_hop = (
                layouts[hop]["results"]["flows"][0]["delivered_fps"]["mean"],
                float(runs[0.0][hop].delivered_fps[0]),
            )
        for c in checks(fixture, layouts[name], runs[0.0][name], one_hop):
            failed += not c.holds
            print(
                f"| {c.layout} | {c.what} | {c.ns3:.3f} | {c.ours:.3f} | {c.band} "
                f"| {'yes' if c.holds else '**no**'} |"
            )
    print(f"\n{failed} figure(s) outside their tolerance.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
