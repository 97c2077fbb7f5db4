"""ns-3's LR-WPAN (IEEE 802.15.4) model on canonical layouts: an independent reference medium.

    /work/ns3venv/bin/python bench/ns3_reference.py -o tests/data/ns3/reference.json
    /work/ns3venv/bin/python bench/ns3_reference.py --markdown tests/data/ns3/reference.json

Needs the optional extra ``validate`` (the ``ns3`` wheel, ns-3.44; docs/ns3-reference.md) and
does not import commsnav, so it runs in a venv that holds only ns-3. The simulation itself is
C++ (bench/ns3_kernel.cc, compiled by cppyy at start): nodes at fixed positions on one
SingleModelSpectrumChannel with a piecewise log-distance loss, unslotted CSMA-CA with the
standard's defaults, acknowledged unicast with macMaxFrameRetries 3, a relay application that
forwards every frame of a flow to the next node of its fixed route, and sources that are
periodic or saturated. Every layout runs for every seed; the fixture keeps per-flow means and
standard deviations over seeds, per-node MAC and PHY counters, and the mean received power of
every ordered node pair, so that another medium can rebuild each layout from the file alone.

``--markdown FILE`` prints the result tables of an existing fixture (no ns-3 needed).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import statistics
import sys
import time
from pathlib import Path
from typing import Any

KERNEL = Path(__file__).with_name("ns3_kernel.cc")

# Radio and MAC settings written into the fixture (docs/ns3-reference.md, "The ns-3 setup").
TX_POWER_DBM = 0.0
SENSITIVITY_DBM = -106.58  # ns-3's LrWpanPhy default (its noise factor 1)
MAC_QUEUE_FRAMES = 16
MAX_FRAME_RETRIES = 3
DATA_PAYLOAD = 73  # Digi's DigiMesh throughput test
BROADCAST_PAYLOAD = 50
WARM_S, MEASURE_S, TAIL_S = 2.0, 60.0, 5.0
SEEDS = [1, 2, 3, 4, 5]

# Piecewise log-distance loss (ns-3 ThreeLogDistancePropagationLossModel): free space at 2.4 GHz
# at 1 m, exponent 3 up to 12 m, then a cliff of exponent 25 that stands for walls.
PROPAGATION = {
    "model": "ns3::ThreeLogDistancePropagationLossModel",
    "reference_loss_db": 40.05,
    "distance0_m": 1.0,
    "distance1_m": 12.0,
    "distance2_m": 40.0,
    "exponent0": 3.0,
    "exponent1": 25.0,
    "exponent2": 25.0,
}
DOMAIN_SPACING_M = 2.0  # chain in one collision domain: 6 hops span 12 m
REUSE_SPACING_M = 10.0  # chain with spatial reuse: neighbours at 10 m, next-but-one at 20 m


def chain(hops: int, variant: str, load: float | str) -> dict[str, Any]:
    spacing = DOMAIN_SPACING_M if variant == "domain" else REUSE_SPACING_M
    tag = "sat" if load == "saturate" else f"{load:g}fps"
    where = (
        "all nodes in each other's range (one collision domain)"
        if variant == "domain"
        else "each node hears only its neighbours (spatial reuse)"
    )
    return {
        "name": f"chain{hops}_{variant}_{tag}",
        "description": f"{hops}-hop chain, {spacing:g} m spacing, {where}; one flow end to end, "
        + ("saturated source" if load == "saturate" else f"{load:g} frames/s offered"),
        "positions": [[i * spacing, 0.0] for i in range(hops + 1)],
        "flows": [{"route": list(range(hops + 1)), "load_fps": load, "payload_bytes": DATA_PAYLOAD}],
        "broadcasts": [],
    }


def layouts() -> list[dict[str, Any]]:
    out = [
        chain(h, variant, load)
        for variant in ("domain", "reuse")
        for load in ("saturate", 10.0, 25.0)
        for h in range(1, 7)
    ]
    for load in ("saturate", 25.0):
        tag = "sat" if load == "saturate" else "25fps"
        out.append({
            "name": f"contenders2_{tag}",
            "description": "two senders in range of each other (and of both receivers), 0->1 and 2->3",
            "positions": [[0.0, 0.0], [0.0, 5.0], [5.0, 0.0], [5.0, 5.0]],
            "flows": [
                {"route": [0, 1], "load_fps": load, "payload_bytes": DATA_PAYLOAD},
                {"route": [2, 3], "load_fps": load, "payload_bytes": DATA_PAYLOAD},
            ],
            "broadcasts": [],
        })
        out.append({
            "name": f"hidden_terminal_{tag}",
            "description": "A=0 and C=2 both send to B=1; A and C out of each other's carrier sense",
            "positions": [[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]],
            "flows": [
                {"route": [0, 1], "load_fps": load, "payload_bytes": DATA_PAYLOAD},
                {"route": [2, 1], "load_fps": load, "payload_bytes": DATA_PAYLOAD},
            ],
            "broadcasts": [],
        })
        out.append({
            "name": f"exposed_terminal_{tag}",
            "description": "B=1 -> A=0 and C=2 -> D=3; B and C hear each other, A does not hear C, "
            "D does not hear B",
            "positions": [[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [30.0, 0.0]],
            "flows": [
                {"route": [1, 0], "load_fps": load, "payload_bytes": DATA_PAYLOAD},
                {"route": [2, 3], "load_fps": load, "payload_bytes": DATA_PAYLOAD},
            ],
            "broadcasts": [],
        })
    ring = [[round(3.0 * math.cos(2 * math.pi * k / 5), 3), round(3.0 * math.sin(2 * math.pi * k / 5), 3)]
            for k in range(5)]
    bcasts = [{"node": k, "payload_bytes": BROADCAST_PAYLOAD, "hz": 10.0} for k in range(5)]
    out.append({
        "name": "broadcast5_data_on_robots_sat",
        "description": "5 robots on a 3 m circle broadcast 50-byte messages at 10 Hz; robot 0 also "
        "sends a saturated data flow to robot 1 (the hybrid's situation)",
        "positions": ring,
        "flows": [{"route": [0, 1], "load_fps": "saturate", "payload_bytes": DATA_PAYLOAD}],
        "broadcasts": bcasts,
    })
    out.append({
        "name": "broadcast5_data_beside_sat",
        "description": "5 robots on a 3 m circle broadcast 50-byte messages at 10 Hz; a separate "
        "pair 5->6 beside them, in range of all, carries a saturated data flow",
        "positions": ring + [[6.0, -1.0], [6.0, 1.0]],
        "flows": [{"route": [5, 6], "load_fps": "saturate", "payload_bytes": DATA_PAYLOAD}],
        "broadcasts": bcasts,
    })
    return out


# ---------------------------------------------------------------- ns-3 side


def load_kernel() -> Any:
    import cppyy  # noqa: F401  (the ns3 wheel's bindings are cppyy)
    from ns import ns  # noqa: F401  (loads the ns-3 libraries and headers)

    cppyy.cppdef(KERNEL.read_text())
    return cppyy.gbl.cnref


def experiment(cn: Any, layout: dict[str, Any], propagation: dict[str, Any] = PROPAGATION) -> Any:
    import cppyy

    vec_d, vec_i = cppyy.gbl.std.vector["double"], cppyy.gbl.std.vector["int"]
    e = cn.Experiment()
    for x, y in layout["positions"]:
        e.positions.push_back(vec_d([float(x), float(y)]))
    for fl in layout["flows"]:
        f = cn.FlowSpec()
        f.route = vec_i(fl["route"])
        f.loadFps = 0.0 if fl["load_fps"] == "saturate" else float(fl["load_fps"])
        f.payloadBytes = fl["payload_bytes"]
        e.flows.push_back(f)
    for bc in layout["broadcasts"]:
        b = cn.BroadcastSpec()
        b.node, b.payloadBytes, b.hz = bc["node"], bc["payload_bytes"], float(bc["hz"])
        e.broadcasts.push_back(b)
    p = cn.PropagationSpec()
    p.txPowerDbm = TX_POWER_DBM
    p.refLossDb = propagation["reference_loss_db"]
    p.d0, p.d1, p.d2 = (propagation[k] for k in ("distance0_m", "distance1_m", "distance2_m"))
    p.n0, p.n1, p.n2 = (propagation[k] for k in ("exponent0", "exponent1", "exponent2"))
    e.prop = p
    e.queueFrames = MAC_QUEUE_FRAMES
    e.warm, e.measure, e.tail = WARM_S, MEASURE_S, TAIL_S
    return e


def mean_sd(xs: list[float], digits: int = 3) -> dict[str, float]:
    sd = statistics.stdev(xs) if len(xs) > 1 else 0.0
    return {"mean": round(statistics.fmean(xs), digits), "sd": round(sd, digits)}


NODE_COUNTERS = {
    "mac_tx_success": "nodeConfirmSuccess",
    "channel_access_failures": "nodeChannelAccessFailure",
    "no_ack_drops": "nodeNoAck",
    "queue_overflow_drops": "nodeOverflow",
    "phy_tx_data_frames": "nodePhyTxData",
    "phy_tx_acks": "nodePhyTxAck",
    "phy_rx_drops": "nodePhyRxDrop",
}


def summarise(layout: dict[str, Any], runs: list[Any]) -> dict[str, Any]:
    t = MEASURE_S
    flows = []
    for f in range(len(layout["flows"])):
        gen = [r.flowGenerated[f] for r in runs]
        dlv = [r.flowDelivered[f] for r in runs]
        flows.append({
            "offered_fps": mean_sd([g / t for g in gen], 2),
            "delivered_fps": mean_sd([d / t for d in dlv], 2),
            "delivered_share": mean_sd([d / g if g else 0.0 for d, g in zip(dlv, gen, strict=True)], 4),
            "source_queue_drops_fps": round(statistics.fmean(r.flowSourceOverflow[f] / t for r in runs), 3),
            "duplicates_filtered_fps": round(statistics.fmean(r.flowDuplicates[f] / t for r in runs), 3),
            "mean_delay_s": round(statistics.fmean(r.flowMeanDelayS[f] for r in runs), 4),
        })
    n = len(layout["positions"])
    counters: dict[str, Any] = {
        "unit": "events per second in the measurement window, per node, mean over seeds"
    }
    for key, attr in NODE_COUNTERS.items():
        counters[key] = [round(statistics.fmean(getattr(r, attr)[i] / t for r in runs), 3) for i in range(n)]
    counters["retransmissions"] = [
        round(max(0.0, a - s - d), 3)
        for a, s, d in zip(counters["phy_tx_data_frames"], counters["mac_tx_success"],
                           counters["no_ack_drops"], strict=True)
    ]
    out: dict[str, Any] = {
        "flows": flows,
        "counters": counters,
        # Times the kernel repaired ns-3.44's cancelled-reception state, summed over seeds.
        "ns3_phy_state_repairs": sum(r.phyRepairs for r in runs),
    }
    if layout["broadcasts"]:
        bres = []
        for b in range(len(layout["broadcasts"])):
            gen = [r.bcastGenerated[b] for r in runs]
            heard = [r.bcastHeard[b] / (n - 1) for r in runs]
            bres.append({
                "offered_hz": mean_sd([g / t for g in gen], 2),
                "heard_share": mean_sd([h / g if g else 0.0 for h, g in zip(heard, gen, strict=True)], 4),
                "queue_drops_hz": round(statistics.fmean(r.bcastOverflow[b] / t for r in runs), 3),
            })
        out["broadcasts"] = bres
    return out


PROBE_LINK_DBM = [-100.0, -104.0, -106.0, -107.0, -108.0, -109.0, -110.0, -112.0]
PROBE_SENSE_DBM = [-108.0, -110.0, -111.0, -112.0, -113.0, -115.0]


def probes(cn: Any) -> dict[str, Any]:
    """Where ns-3's PHY decodes and senses: one seed, 20 s, exponent 3 without the cliff."""
    free = dict(PROPAGATION, distance1_m=5000.0, distance2_m=6000.0)

    def distance(prx: float) -> float:
        return float(10 ** ((TX_POWER_DBM - free["reference_loss_db"] - prx) / (10 * free["exponent0"])))

    def run(layout: dict[str, Any]) -> Any:
        e = experiment(cn, {"broadcasts": [], **layout}, free)
        e.measure = 20.0
        return e.Run(1)

    link = []
    for prx in PROBE_LINK_DBM:
        flow = {"route": [0, 1], "load_fps": 10.0, "payload_bytes": DATA_PAYLOAD}
        r = run({"positions": [[0.0, 0.0], [distance(prx), 0.0]], "flows": [flow]})
        share = r.flowDelivered[0] / r.flowGenerated[0]
        link.append({"rx_power_dbm": prx, "delivered_share": round(share, 3)})
    sense = []
    for prx in PROBE_SENSE_DBM:
        d = distance(prx)
        flows = [{"route": [0, 1], "load_fps": "saturate", "payload_bytes": DATA_PAYLOAD},
                 {"route": [2, 3], "load_fps": "saturate", "payload_bytes": DATA_PAYLOAD}]
        r = run({"positions": [[0.0, 0.0], [-1.0, 0.0], [d, 0.0], [d + 1.0, 0.0]], "flows": flows})
        sense.append({
            "rx_power_dbm": prx,
            "delivered_fps": [round(r.flowDelivered[f] / 20.0, 1) for f in (0, 1)],
            "channel_access_failures_per_s": [round(r.nodeChannelAccessFailure[i] / 20.0, 2) for i in (0, 2)],
        })
    return {
        "notes": "Measured with this kernel (seed 1, 20 s) under the same PHY and MAC but a plain "
        "exponent-3 loss, to place a pair at a stated received power. link: one hop offered 10 "
        "frames/s of 73 bytes, the share delivered. carrier_sense: two saturated senders 0->1 and "
        "2->3 (receivers 1 m behind their senders), the senders at the stated power from each "
        "other; senders that sense each other share the air and meet channel access failures.",
        "link": link,
        "carrier_sense": sense,
    }


def generate(argv: list[str]) -> dict[str, Any]:
    from importlib.metadata import version

    cn = load_kernel()
    result_layouts = []
    rx_power: dict[str, list[list[float | None]]] = {}
    t0 = time.perf_counter()
    for layout in layouts():
        e = experiment(cn, layout)
        n = len(layout["positions"])
        flat = list(e.RxPowerMatrix())
        rx_power[layout["name"]] = [
            [None if i == j else round(flat[i * n + j], 2) for j in range(n)] for i in range(n)
        ]
        t = time.perf_counter()
        runs = [e.Run(seed) for seed in SEEDS]
        entry = dict(layout)
        entry.update({"duration_s": MEASURE_S, "warmup_s": WARM_S, "tail_s": TAIL_S, "seeds": SEEDS})
        entry["results"] = summarise(layout, runs)
        result_layouts.append(entry)
        fps = [f["delivered_fps"]["mean"] for f in entry["results"]["flows"]]
        wall = time.perf_counter() - t
        print(f"{layout['name']:34s} delivered fps {fps}  ({wall:.1f} s)", file=sys.stderr)
    print(f"all layouts: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    phy_probes = probes(cn)
    return {
        "ns3_version": version("ns3"),
        "generated_by": "bench/ns3_reference.py " + shlex.join(argv),
        "phy": {
            "standard": "IEEE 802.15.4 2.4 GHz O-QPSK (ns3::lrwpan::LrWpanPhy)",
            "bitrate_bps": 250000,
            "tx_power_dbm": TX_POWER_DBM,
            "rx_sensitivity_dbm": SENSITIVITY_DBM,
            "noise_floor_dbm": round(10 * math.log10(1.3803e-23 * 290.0 * 5e6 * 1e3), 2),
            "noise_note": "thermal noise kT over the 5 MHz the model integrates (noise factor 1)",
            "cca": "mode 1: busy while the PHY receives or transmits a frame, or energy >= "
            "sensitivity + 10 dB; a frame is locked when its SINR > -5 dB at its start",
            "error_model": "ns3::lrwpan::LrWpanErrorModel (O-QPSK DSSS BER from SINR)",
            "probes": phy_probes,
        },
        "mac": {
            "csma": "unslotted CSMA-CA, macMinBE 3, macMaxBE 5, macMaxCSMABackoffs 4",
            "unicast": f"acknowledged, macMaxFrameRetries {MAX_FRAME_RETRIES}",
            "broadcast": "destination ff:ff, no acknowledgement",
            "tx_queue_frames": MAC_QUEUE_FRAMES,
            "mac_header_bytes": 11,
            "fcs_bytes": 2,
            "channel": "one channel (11), one SingleModelSpectrumChannel",
        },
        "traffic": {
            "periodic": "a frame every 1/load_fps s from a uniform random phase in [0, 1/load_fps)",
            "saturate": "the source hands a new frame to its MAC as soon as the MAC confirms the "
            "previous one (one source frame in the MAC at any time); relays forward every frame "
            "they receive into their own MAC queue",
            "measurement": "frames generated in [warmup_s, warmup_s + duration_s) are counted; "
            "a frame counts as delivered if it reaches the destination before the run ends "
            "tail_s later; *_fps figures are counts divided by duration_s",
        },
        "propagation": {
            **PROPAGATION,
            "formula": "L(d) = L0 + 10 n0 log10(d/d0) for d0<=d<d1; + 10 n1 log10(d/d1) for "
            "d1<=d<d2; + 10 n2 log10(d/d2) beyond; received power = tx_power_dbm - L(d)",
            "delay_model": "ns3::ConstantSpeedPropagationDelayModel",
            "notes": "Free-space loss at 1 m (40.05 dB at 2.4 GHz), exponent 3 to 12 m: every pair "
            "closer than 12 m receives at least -72.4 dBm, 34 dB above the noise floor (clearly "
            "decodable, and sensed by CCA). Beyond 12 m an exponent of 25 stands for walls: at 20 m "
            "a pair receives -127.9 dBm, 21 dB below the noise floor and 16 dB below the -5 dB "
            "SINR at which the PHY locks onto a frame (not decodable, not sensed, negligible "
            "interference). Positions: chains in one collision domain at 2 m spacing (6 hops span "
            "12 m); chains with spatial reuse, hidden and exposed terminals at 10 m spacing "
            "(neighbours -70.1 dBm, next-but-one -127.9 dBm); the other layouts within 10 m.",
            "rx_power_dbm": rx_power,
        },
        "layouts": result_layouts,
    }


# ---------------------------------------------------------------- tables


def fmt(ms: dict[str, float], digits: int = 1) -> str:
    return f"{ms['mean']:.{digits}f} ± {ms['sd']:.{digits}f}"


def markdown(ref: dict[str, Any]) -> str:
    by_name = {lay["name"]: lay for lay in ref["layouts"]}
    lines = [
        f"ns-3 {ref['ns3_version']}, {len(ref['layouts'][0]['seeds'])} seeds, "
        f"{ref['layouts'][0]['duration_s']:g} s each; ± is the sd over seeds.",
        "",
        "Chains (73-byte payloads), delivered frames/s and delivered share; "
        "\"of 1 hop\" is the saturated throughput over the saturated one-hop throughput, "
        "\"sat: share\" what a saturated source's frames deliver of those it sent.",
        "",
        "| hops | variant | saturated fps | of 1 hop | sat: share | 10 fps: share | 25 fps: share "
        "| CAF/s | retx/s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for variant in ("domain", "reuse"):
        one = by_name[f"chain1_{variant}_sat"]["results"]["flows"][0]["delivered_fps"]["mean"]
        for h in range(1, 7):
            sat = by_name[f"chain{h}_{variant}_sat"]["results"]
            d = sat["flows"][0]["delivered_fps"]
            s10 = by_name[f"chain{h}_{variant}_10fps"]["results"]["flows"][0]["delivered_share"]
            s25 = by_name[f"chain{h}_{variant}_25fps"]["results"]["flows"][0]["delivered_share"]
            caf = sum(sat["counters"]["channel_access_failures"])
            retx = sum(sat["counters"]["retransmissions"])
            lines.append(
                f"| {h} | {variant} | {fmt(d)} | {d['mean'] / one:.3f} "
                f"| {fmt(sat['flows'][0]['delivered_share'], 3)} | {fmt(s10, 3)} | {fmt(s25, 3)} "
                f"| {caf:.2f} | {retx:.1f} |"
            )
    lines += [
        "",
        "Other layouts, per flow: offered and delivered frames/s, delivered share, and the flow "
        "source's channel access failures and NO_ACK drops per second.",
        "",
        "| layout | flow | offered fps | delivered fps | share | src CAF/s | src no-ack/s |",
        "|---|---|---|---|---|---|---|",
    ]
    for lay in ref["layouts"]:
        if lay["name"].startswith("chain"):
            continue
        c = lay["results"]["counters"]
        for fl, res in zip(lay["flows"], lay["results"]["flows"], strict=True):
            src = fl["route"][0]
            route = "->".join(str(i) for i in fl["route"])
            lines.append(
                f"| {lay['name']} | {route} | {fmt(res['offered_fps'])} | {fmt(res['delivered_fps'])} "
                f"| {fmt(res['delivered_share'], 3)} | {c['channel_access_failures'][src]:.2f} "
                f"| {c['no_ack_drops'][src]:.2f} |"
            )
        for bc, res in zip(lay["broadcasts"], lay["results"].get("broadcasts", []), strict=True):
            lines.append(
                f"| {lay['name']} | {bc['node']} broadcast {bc['hz']:g} Hz | {fmt(res['offered_hz'])} "
                f"| - | heard {fmt(res['heard_share'], 3)} | - | - |"
            )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, help="write the fixture here")
    ap.add_argument("--markdown", type=Path, metavar="FIXTURE", help="print the tables of a fixture")
    args = ap.parse_args()
    if args.markdown:
        print(markdown(json.loads(args.markdown.read_text())))
        return
    if not args.output:
        ap.error("give -o FILE (generate) or --markdown FIXTURE (print)")
    ref = generate(sys.argv[1:])
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(ref, indent=1) + "\n")
    print(markdown(ref))


if __name__ == "__main__":
    main()
