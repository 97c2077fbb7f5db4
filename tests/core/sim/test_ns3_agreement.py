"""Our shared medium against ns-3's LR-WPAN reference, within the committed tolerances.

The fixture ``tests/data/ns3/reference.json`` holds what ns-3 delivered on canonical layouts
(docs/ns3-reference.md); ``bench/ns3_compare.py`` rebuilds a layout in our medium (the
fixture's received powers, noise floor, CCA threshold, frame overhead, retries and queue,
``pipeline`` 0) and holds each figure to its tolerance of docs/channel.md ("Against ns-3",
written before the comparison was run). The tolerances are not widened and the medium's
constants are not changed to fit: where our medium is outside a band, the case is a strict
expected failure with the measured figures, and docs/channel.md says which model is believed.

Runs are short: ``SECONDS`` simulated seconds for each of ``SEEDS``. That leaves a binomial
spread (one sd) on a share p of n decided frames of ``sqrt(p (1 - p) / n)``: for a stream of
25 frames/s, n = 1000 and at p = 0.98 the sd is 0.0044 (0.0069 at 10 frames/s, n = 400), a
fifth of the narrowest share band (0.02); a saturated clear hop delivers ~8000 frames, and the
run-to-run sd of a saturated rate is about 1 % (within 0.05 of the 1.13 the clear hop's ratio
is expected at). Cases are chosen to cover every class of the table, not every layout (the
bench runs all 44).
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "bench"))

import ns3_compare as nc  # noqa: E402  (the adapter; needs no ns-3)

from commsnav.core.sim.layout import static_links  # noqa: E402

SECONDS = 20.0
SEEDS = (1, 2)
FIXTURE = nc.load_fixture()
LAYOUTS = {lay["name"]: lay for lay in FIXTURE["layouts"]}


@functools.cache
def ours(name: str) -> nc.Ours:
    return nc.run_ours(FIXTURE, LAYOUTS[name], pipeline=0.0, duration=SECONDS, seeds=SEEDS)


def figure(name: str, what: str) -> nc.Check:
    one_hop = None
    if nc.layout_class(name) == "chain_sat":
        hop = "chain1_domain_sat" if "_domain_" in name else "chain1_reuse_sat"
        one_hop = (
            LAYOUTS[hop]["results"]["flows"][0]["delivered_fps"]["mean"],
            float(ours(hop).delivered_fps[0]),
        )
    found = [c for c in nc.checks(FIXTURE, LAYOUTS[name], ours(name), one_hop) if c.what == what]
    assert len(found) == 1, (name, what)
    return found[0]


def off(reason: str) -> pytest.MarkDecorator:
    return pytest.mark.xfail(strict=True, reason=reason)


EQUAL_POWER = (
    "frames of equal power collide at the receiver: ours decodes neither, ns-3 keeps the first with "
    "its O-QPSK DSSS error model (~0.9 of frames at 0 dB SINR); docs/channel.md, 'Against ns-3'"
)
CASES = [
    ("chain1_domain_sat", "0->1 fps"),
    ("chain1_reuse_sat", "0->1 fps"),
    ("chain1_reuse_25fps", "0->1 share"),
    ("chain1_domain_10fps", "0->1 share"),
    ("chain4_domain_10fps", "0->4 share"),
    ("chain4_domain_25fps", "0->4 share"),
    ("chain6_domain_25fps", "0->6 share"),
    ("chain4_reuse_25fps", "0->4 share"),
    ("chain6_reuse_25fps", "0->6 share"),
    ("chain2_domain_sat", "of 1 hop"),
    ("chain3_domain_sat", "of 1 hop"),
    ("chain6_domain_sat", "of 1 hop"),
    ("chain2_reuse_sat", "of 1 hop"),
    pytest.param(
        "chain3_reuse_sat",
        "of 1 hop",
        marks=off("of 1 hop: ns-3 0.421, ours 0.320 here (bench, 30 s x 3 seeds: 0.319); " + EQUAL_POWER),
    ),
    pytest.param(
        "chain6_reuse_sat",
        "of 1 hop",
        marks=off("of 1 hop: ns-3 0.340, ours 0.233 here (bench: 0.232); " + EQUAL_POWER),
    ),
    ("contenders2_sat", "0->1 fps"),
    ("contenders2_sat", "2->3 fps"),
    ("exposed_terminal_sat", "1->0 fps"),
    ("exposed_terminal_sat", "2->3 fps"),
    ("contenders2_25fps", "0->1 share"),
    ("exposed_terminal_25fps", "2->3 share"),
    pytest.param(
        "hidden_terminal_sat",
        "0->1 fps",
        marks=off("ns-3 89.2 frames/s, ours 2.65 here (ratio 0.030; bench 2.41, 0.027); " + EQUAL_POWER),
    ),
    pytest.param(
        "hidden_terminal_25fps",
        "0->1 share",
        marks=off("ns-3 1.000, ours 0.545 here (bench: 0.530); " + EQUAL_POWER),
    ),
    ("broadcast5_data_on_robots_sat", "0->1 fps"),
    ("broadcast5_data_beside_sat", "5->6 fps"),
    pytest.param(
        "broadcast5_data_beside_sat",
        "heard share",
        marks=off(
            "heard share: ns-3 0.746, ours 0.642 here (bench: 0.644), just outside the band; "
            "the same causes as the robots' layout; docs/channel.md"
        ),
    ),
    pytest.param(
        "broadcast5_data_on_robots_sat",
        "heard share",
        marks=off(
            "heard share: ns-3 0.803, ours 0.662 here (bench: 0.654); without a LIFS our data link holds the "
            "air longer, so the broadcasters meet more channel access failures (11-13 % of their frames, "
            "ns-3 7 %), and ns-3 keeps overlapped frames at lower SINR; docs/channel.md"
        ),
    ),
]


@pytest.mark.parametrize(("name", "what"), CASES)
def test_our_medium_agrees_with_ns3_within_the_committed_tolerance(name, what):
    c = figure(name, what)
    assert c.holds, f"{name} {what}: ns-3 {c.ns3:.3f}, ours {c.ours:.3f}, {c.band}"


def test_every_tolerance_class_is_covered():
    classes = {nc.layout_class(c[0] if isinstance(c[0], str) else c[0][0]) for c in CASES}
    assert classes == {
        "hop_sat",
        "hop_stream",
        "chain_stream",
        "chain_sat",
        "contend_sat",
        "hidden_sat",
        "pair_stream",
        "broadcast",
    }


@pytest.mark.parametrize("name", ["contenders2_sat", "chain3_reuse_sat", "broadcast5_data_beside_sat"])
def test_the_rebuilt_links_have_the_fixtures_received_powers(name):
    """Independent of the adapter's table: the medium's SNRs plus the noise floor are the fixture's matrix."""
    lay = LAYOUTS[name]
    links = static_links(nc.fixture_channel(FIXTURE, lay), np.asarray(lay["positions"], dtype=np.float64))
    want = np.array(
        [[np.nan if v is None else v for v in row] for row in FIXTURE["propagation"]["rx_power_dbm"][name]]
    )
    off_diag = ~np.eye(len(want), dtype=bool)
    got = FIXTURE["phy"]["noise_floor_dbm"] + 10.0 * np.log10(links.snr[off_diag])
    np.testing.assert_allclose(got, want[off_diag], atol=0.011)
    assert np.all(links.success[off_diag][want[off_diag] >= -95.0] > 0.999)  # clear pairs decode alone


def test_the_channel_refuses_a_distance_the_fixture_does_not_list():
    ch = nc.fixture_channel(FIXTURE, LAYOUTS["contenders2_sat"])
    with pytest.raises(ValueError, match="does not list"):
        ch.snr_db(np.array([[0.0, 6.0]]), np.zeros((1, 2)))


def test_the_medium_constants_are_mapped_from_the_fixture():
    spec = nc.medium_spec(FIXTURE, pipeline=0.0)
    phy, mac = FIXTURE["phy"], FIXTURE["mac"]
    assert spec.frame_overhead == 6 + mac["mac_header_bytes"] + mac["fcs_bytes"] == 19
    assert spec.carrier_sense_dbm == pytest.approx(phy["rx_sensitivity_dbm"] + 10.0)
    assert spec.mac_retries == 3 and spec.bitrate == phy["bitrate_bps"] and spec.pipeline == 0.0


def test_a_clear_hop_without_pipeline_sends_at_the_standards_timing_without_an_ifs():
    """Oracle for difference 1 of docs/channel.md: backoff 3.5 x 320 us, 320 us to the frame, 92 B, ACK."""
    per_frame = 3.5 * 320e-6 + 320e-6 + 92 * 32e-6 + 192e-6 + 352e-6
    assert float(ours("chain1_domain_sat").delivered_fps[0]) == pytest.approx(1.0 / per_frame, rel=0.02)
