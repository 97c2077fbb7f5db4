"""The ns-3 LR-WPAN reference fixture (tests/data/ns3/reference.json; docs/ns3-reference.md).

No ns-3 here: the fixture is read as committed. ``problems`` lists everything wrong with a
fixture; the committed one must have none, and corrupted copies must be caught.
"""

from __future__ import annotations

import copy
import json
import math
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "tests" / "data" / "ns3" / "reference.json"
sys.path.insert(0, str(ROOT / "bench"))

import ns3_reference  # noqa: E402  (the generator; importing it needs no ns-3)

TOP_KEYS = {"ns3_version", "generated_by", "phy", "mac", "traffic", "propagation", "layouts"}
LAYOUT_KEYS = {"name", "description", "positions", "flows", "broadcasts", "duration_s", "seeds", "results"}
CLEAR_DBM, APART_DBM = -95.0, -120.0  # docs/ns3-reference.md: no pair between the two


def three_log_distance_loss(d: float, p: dict[str, Any]) -> float:
    """ns-3's ThreeLogDistancePropagationLossModel, written from its documented formula."""
    d0, d1, d2 = p["distance0_m"], p["distance1_m"], p["distance2_m"]
    n0, n1, n2 = p["exponent0"], p["exponent1"], p["exponent2"]
    loss = p["reference_loss_db"]
    if d < d0:
        return float(loss)
    if d < d1:
        return float(loss + 10 * n0 * math.log10(d / d0))
    loss += 10 * n0 * math.log10(d1 / d0)
    if d < d2:
        return float(loss + 10 * n1 * math.log10(d / d1))
    return float(loss + 10 * n1 * math.log10(d2 / d1) + 10 * n2 * math.log10(d / d2))


def _flow_problems(
    fl: dict[str, Any], res: dict[str, Any], n: int, rx: list[list[Any]] | None
) -> list[str]:
    out: list[str] = []
    route, load = fl["route"], fl["load_fps"]
    if len(route) < 2 or len(set(route)) != len(route) or not all(0 <= v < n for v in route):
        out.append(f"route {route} is not a path over distinct nodes of the layout")
    elif rx is not None:
        hops = zip(route, route[1:], strict=False)
        if any(rx[a][b] is None or rx[a][b] < CLEAR_DBM for a, b in hops):
            out.append(f"a hop of route {route} is not a clear link")
    if not (load == "saturate" or (isinstance(load, int | float) and load > 0)):
        out.append(f"load_fps {load!r} is neither a positive number nor 'saturate'")
    offered, delivered = res["offered_fps"]["mean"], res["delivered_fps"]["mean"]
    share = res["delivered_share"]["mean"]
    if not 0.0 <= share <= 1.0:
        out.append(f"delivered share {share} outside [0, 1]")
    if delivered > offered + 1e-9:
        out.append(f"delivers {delivered} > offered {offered}")
    if offered > 0 and abs(share - delivered / offered) > 0.02:
        out.append(f"share {share} disagrees with delivered/offered")
    if any(res[k]["sd"] < 0 for k in ("offered_fps", "delivered_fps", "delivered_share")):
        out.append("negative standard deviation")
    if load != "saturate" and abs(offered - load) > 0.05:
        out.append(f"offers {offered} fps, its load is {load}")
    return out


def _layout_problems(lay: dict[str, Any], ref: dict[str, Any]) -> list[str]:
    name = lay.get("name", "?")
    missing = LAYOUT_KEYS - lay.keys()
    if missing:
        return [f"{name}: missing keys {sorted(missing)}"]
    out: list[str] = []
    n = len(lay["positions"])
    rx = ref["propagation"]["rx_power_dbm"].get(name)
    if rx is None or len(rx) != n or any(len(row) != n for row in rx):
        out.append(f"{name}: rx_power_dbm is not an {n}x{n} matrix")
        rx = None
    tx = ref["phy"]["tx_power_dbm"]
    for i, (xi, yi) in enumerate(lay["positions"]):
        for j, (xj, yj) in enumerate(lay["positions"]):
            if i == j or rx is None:
                continue
            want = tx - three_log_distance_loss(math.hypot(xi - xj, yi - yj), ref["propagation"])
            if rx[i][j] is None or abs(rx[i][j] - want) > 0.01:
                out.append(f"{name}: rx power {i}->{j} is {rx[i][j]}, the loss formula gives {want:.2f}")
            elif APART_DBM < rx[i][j] < CLEAR_DBM:
                out.append(f"{name}: pair {i}->{j} at {rx[i][j]} dBm is neither clear nor apart")
    results = lay["results"]
    if len(results["flows"]) != len(lay["flows"]):
        out.append(f"{name}: {len(lay['flows'])} flows but {len(results['flows'])} results")
    for k, (fl, res) in enumerate(zip(lay["flows"], results["flows"], strict=False)):
        out += [f"{name} flow {k}: {p}" for p in _flow_problems(fl, res, n, rx)]
    for key, values in results["counters"].items():
        if key != "unit" and (len(values) != n or any(v < 0 for v in values)):
            out.append(f"{name}: counter {key} is not {n} non-negative numbers")
    for b in lay["broadcasts"]:
        if not 0 <= b["node"] < n or b["hz"] <= 0 or b["payload_bytes"] <= 0:
            out.append(f"{name}: broadcast {b} is not a node of the layout at a positive rate")
    return out


def _probe_problems(probes: dict[str, Any]) -> list[str]:
    out: list[str] = []
    link = sorted(probes["link"], key=lambda p: -p["rx_power_dbm"])
    shares = [p["delivered_share"] for p in link]
    if any(not 0.0 <= v <= 1.0 for v in shares) or shares != sorted(shares, reverse=True):
        out.append(f"link probe shares {shares} are not in [0, 1] and falling with the power")
    if shares[0] != 1.0 or shares[-1] != 0.0:
        out.append("the link probe does not span a clear and a dead link")
    for p in probes["carrier_sense"]:
        if len(p["delivered_fps"]) != 2 or any(v < 0 for v in p["channel_access_failures_per_s"]):
            out.append(f"carrier-sense probe {p} is malformed")
    return out


def problems(ref: dict[str, Any]) -> list[str]:
    """Every way in which ``ref`` is not a well-formed, self-consistent reference fixture."""
    missing = TOP_KEYS - ref.keys()
    if missing:
        return [f"missing top-level keys {sorted(missing)}"]
    out: list[str] = []
    if "probes" not in ref["phy"]:
        out.append("phy has no probes")
    else:
        out += _probe_problems(ref["phy"]["probes"])
    names = [lay.get("name") for lay in ref["layouts"]]
    if len(set(names)) != len(names):
        out.append("layout names are not unique")
    for lay in ref["layouts"]:
        out += _layout_problems(lay, ref)
    return out


@pytest.fixture(scope="module")
def ref() -> dict[str, Any]:
    return dict(json.loads(FIXTURE.read_text()))


def _flows(ref: dict[str, Any], name: str) -> list[dict[str, Any]]:
    lay = next(lay for lay in ref["layouts"] if lay["name"] == name)
    return list(lay["results"]["flows"])


def test_the_committed_fixture_is_well_formed_and_consistent(ref: dict[str, Any]) -> None:
    assert problems(ref) == []
    assert FIXTURE.stat().st_size < 200_000


def test_the_fixture_holds_the_layouts_the_script_defines(ref: dict[str, Any]) -> None:
    keys = ("name", "positions", "flows", "broadcasts")
    committed = [{k: lay[k] for k in keys} for lay in ref["layouts"]]
    assert committed == [{k: lay[k] for k in keys} for lay in ns3_reference.layouts()]


def test_a_clear_hop_below_capacity_delivers_what_it_is_offered(ref: dict[str, Any]) -> None:
    for variant in ("domain", "reuse"):
        for load in ("10fps", "25fps"):
            (flow,) = _flows(ref, f"chain1_{variant}_{load}")
            assert flow["delivered_share"]["mean"] >= 0.99


def test_the_hidden_terminal_loses_frames(ref: dict[str, Any]) -> None:
    for flow in _flows(ref, "hidden_terminal_sat"):
        assert flow["delivered_share"]["mean"] < 0.95


def test_clear_links_decode_and_sense_with_margin(ref: dict[str, Any]) -> None:
    # The layouts' clear pairs (>= -95 dBm) are far above where the probes stop decoding, and their
    # separated pairs (<= -120 dBm) far below where the senders stop sensing each other.
    probes = ref["phy"]["probes"]
    assert min(p["rx_power_dbm"] for p in probes["link"] if p["delivered_share"] == 1.0) < CLEAR_DBM - 5
    sensed = [p for p in probes["carrier_sense"] if max(p["channel_access_failures_per_s"]) > 0]
    apart = [p for p in probes["carrier_sense"] if max(p["channel_access_failures_per_s"]) == 0]
    assert sensed and apart
    assert max(p["rx_power_dbm"] for p in apart) > APART_DBM + 5


def test_the_exposed_terminal_only_waits(ref: dict[str, Any]) -> None:
    for name, least in (("exposed_terminal_25fps", 0.98), ("exposed_terminal_sat", 0.90)):
        for flow in _flows(ref, name):
            assert flow["delivered_share"]["mean"] >= least


def test_the_tables_print_from_the_fixture_alone(ref: dict[str, Any]) -> None:
    table = ns3_reference.markdown(ref)
    for variant in ("domain", "reuse"):
        for h in range(1, 7):
            assert f"| {h} | {variant} |" in table
    assert "hidden_terminal_sat" in table and "broadcast 10 Hz" in table


def _corrupt(ref: dict[str, Any], how: int, which: int) -> dict[str, Any]:
    bad = copy.deepcopy(ref)
    lay = bad["layouts"][which % len(bad["layouts"])]
    flow, res = lay["flows"][0], lay["results"]["flows"][0]
    n = len(lay["positions"])
    if how == 0:
        flow["route"] = flow["route"] + [flow["route"][0]]  # a loop
    elif how == 1:
        flow["route"] = [flow["route"][0], n]  # a node that does not exist
    elif how == 2:
        res["delivered_fps"]["mean"] = res["offered_fps"]["mean"] + 1.0
    elif how == 3:
        res["delivered_share"]["mean"] = 1.5
    elif how == 4:
        lay["positions"][-1] = [lay["positions"][-1][0] + 1.0, lay["positions"][-1][1]]
    elif how == 5:
        lay["results"]["counters"]["no_ack_drops"][0] = -1.0
    elif how == 6:
        del lay["seeds"]
    elif how == 7:
        bad["phy"]["probes"]["link"][which % len(bad["phy"]["probes"]["link"])]["delivered_share"] = 1.2
    else:
        del bad["propagation"]
    return bad


@settings(max_examples=40, deadline=None)
@given(how=st.integers(0, 8), which=st.integers(0, 10_000))
def test_a_corrupted_fixture_is_caught(how: int, which: int) -> None:
    ref = json.loads(FIXTURE.read_text())
    assert problems(_corrupt(ref, how, which)) != []
