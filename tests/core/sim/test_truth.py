"""The trial's true world (core/sim/truth.py): mismatch draws, links and what run.json records.

Complements tests/core/sim/test_world.py (lab-tee end to end) with direct checks against the
channel model: the mismatch is the model with shifted parameters, drawn per trial from the seed
in a stated order, and the links are the model's with the world's extra loss.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.channel import FinkChannel, PolynomialChannel, pair_distances, wall_crossings
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.world_spec import WorldSpec
from commsnav.core.sim.fading import ShadowingField
from commsnav.core.sim.truth import TrueWorld, WorldDraw, draw_mismatch
from helpers import with_channel, with_world


@pytest.fixture(scope="module")
def tee():
    return load_mission("lab-tee")


@settings(max_examples=60, deadline=None)
@given(dl0=st.floats(-10, 10), dn=st.floats(-1, 1), dw=st.floats(-3, 3),
       d=st.sampled_from([0.0, 0.01, 0.05, 0.7, 3.0, 25.0]), walls=st.integers(0, 3))
def test_the_mismatch_is_the_model_with_shifted_parameters(dl0, dn, dw, d, walls):
    """Guards the extra loss (its signs, the log-distance term and the wall term): a link loses
    exactly what the model with L0 + dL0, n + dn and wall + dw says, down to the closest distance."""
    model = FinkChannel(l0_dbm=-45.0, path_loss_exponent=2.5, wall_loss_db=4.0)
    shifted = FinkChannel(l0_dbm=-45.0 + dl0, path_loss_exponent=2.5 + dn, wall_loss_db=4.0 + dw)
    draw = WorldDraw("gaussian", dl0, dn, dw)
    dist, w = np.array([d]), np.array([float(walls)])
    got = model.received_dbm(dist, w, draw.extra_loss_db(dist, w))
    np.testing.assert_allclose(got, shifted.received_dbm(dist, w), atol=1e-9)


def gaussian(mission, **std):
    return with_world(mission, world=WorldSpec(mismatch="gaussian", **std))


def test_no_mismatch_draws_nothing_and_changes_nothing(tee):
    flat = with_world(tee, world="none")
    rng, twin = np.random.default_rng(4), np.random.default_rng(4)
    assert draw_mismatch(flat, rng) == WorldDraw()
    assert rng.random() == twin.random()


def test_each_offset_comes_from_its_own_standard_deviation(tee):
    """Only the parameter whose spread is given moves (the spreads are not mixed up)."""
    rng = np.random.default_rng(0)
    for std, moved in ((dict(l0_std_db=3.0, path_loss_exponent_std=0.0, wall_loss_std_db=0.0), 0),
                       (dict(l0_std_db=0.0, path_loss_exponent_std=0.3, wall_loss_std_db=0.0), 1),
                       (dict(l0_std_db=0.0, path_loss_exponent_std=0.0, wall_loss_std_db=2.0), 2)):
        draws = [draw_mismatch(gaussian(tee, **std), rng) for _ in range(200)]
        offsets = np.array([[d.l0_offset_db, d.exponent_offset, d.wall_offset_db] for d in draws])
        assert (offsets[:, [k for k in range(3) if k != moved]] == 0.0).all()
        assert offsets[:, moved].std() > 0 and (offsets[:, moved] > 0).any() and (offsets[:, moved] < 0).any()
        assert all(d.mismatch == "gaussian" for d in draws)


def test_a_wide_spread_never_gives_an_exponent_below_one_or_a_wall_that_amplifies(tee):
    mission = gaussian(with_channel(tee, path_loss_exponent=1.5, wall_loss_db=2.0), l0_std_db=20.0,
                       path_loss_exponent_std=2.0, wall_loss_std_db=10.0)
    rng = np.random.default_rng(1)
    draws = [draw_mismatch(mission, rng) for _ in range(500)]
    n = np.array([1.5 + d.exponent_offset for d in draws])
    wall = np.array([2.0 + d.wall_offset_db for d in draws])
    assert n.min() == pytest.approx(1.0) and (n > 1.0).mean() > 0.5
    assert wall.min() == pytest.approx(0.0) and (wall > 0.0).mean() > 0.5
    l0 = np.array([d.l0_offset_db for d in draws])
    assert l0.min() < -30.0 and l0.max() > 30.0  # L0 is not clamped


def test_a_trial_draws_its_shadowing_then_its_mismatch_from_the_seed(tee):
    """Every system of a trial meets the same world: the order of the draws is fixed."""
    world = TrueWorld.create(tee, np.random.default_rng(9))
    rng = np.random.default_rng(9)
    sim = tee.spec.simulation
    shadow = ShadowingField.create(len(tee.ids), sim.shadowing_db, sim.correlation_distance, rng)
    assert np.array_equal(world.shadow.frequencies, shadow.frequencies)
    assert np.array_equal(world.shadow.phase, shadow.phase)
    assert world.draw == draw_mismatch(tee, rng)
    assert world.fast_std == sim.fast_fading and world.channel == tee.channel()


def formation():
    return np.array([[0.5, 0.5], [4.0, 1.0], [1.0, 6.0], [7.0, 7.0]])


def fink_world(fast_std=0.0, draw=None, walls=((2.0, -5.0, 2.0, 20.0),)):
    draw = WorldDraw("gaussian", 2.0, 0.3, 1.5) if draw is None else draw
    channel = FinkChannel(l0_dbm=-45.0, wall_loss_db=3.0, walls=np.array(walls, dtype=float),
                          wall_weights=np.ones(len(walls)))
    shadow = ShadowingField.create(4, 4.0, 2.0, np.random.default_rng(3))
    return TrueWorld(channel, shadow, draw, fast_std)


def test_links_are_the_model_with_the_shadowing_and_the_mismatch():
    world = fink_world()
    x = formation()
    state = world.links(x, np.random.default_rng(0))
    dist = pair_distances(x[None])[0]
    crossed = wall_crossings(x[None], world.channel.walls, world.channel.wall_weights)[0]
    assert crossed.sum() > 0  # the wall is in the way of some links
    extra = world.shadow.loss_db(x) + world.draw.extra_loss_db(dist, crossed)
    mean, _ = world.channel.rate_of(dist, crossed, extra)
    np.fill_diagonal(mean, 0.0)
    np.testing.assert_allclose(state.mean, mean, atol=1e-12)
    np.testing.assert_array_equal(state.success, state.mean)  # no fast fading
    assert not state.fading.any()
    # the SNR the medium uses is the one the mean rate comes from (zero on the diagonal)
    off = ~np.eye(4, dtype=bool)
    np.testing.assert_allclose(world.channel.mean_at_sinr(state.snr)[off], state.mean[off], atol=1e-9)
    assert (np.diag(state.snr) == 0).all() and (np.diag(state.mean) == 0).all()


def test_the_world_without_mismatch_ignores_the_offsets_it_carries():
    """``mismatch: none`` means the model's mean channel (plus shadowing), whatever the offsets say."""
    x = formation()
    none = fink_world(draw=WorldDraw("none", 5.0, 0.5, 3.0)).links(x, np.random.default_rng(0))
    zero = fink_world(draw=WorldDraw("gaussian")).links(x, np.random.default_rng(0))
    np.testing.assert_allclose(none.mean, zero.mean, atol=1e-12)


def test_fast_fading_is_zero_mean_noise_of_its_std_on_the_clipped_success():
    world = fink_world(fast_std=0.1)
    x = formation()
    rng = np.random.default_rng(0)
    states = [world.links(x, rng) for _ in range(400)]
    fading = np.array([s.fading for s in states])
    assert fading.std() == pytest.approx(0.1, rel=0.05) and abs(fading.mean()) < 0.01
    for s in states[:20]:
        np.testing.assert_allclose(s.success[~np.eye(4, dtype=bool)],
                                   np.clip(s.mean + s.fading, 0, 1)[~np.eye(4, dtype=bool)])
        assert (np.diag(s.success) == 0).all() and s.success.min() >= 0 and s.success.max() <= 1
    still = fink_world()
    rng, twin = np.random.default_rng(5), np.random.default_rng(5)
    still.links(x, rng)
    assert rng.random() == twin.random()  # no fading, no draw


def test_run_json_records_the_true_parameters_of_the_world():
    rec = fink_world().record()
    assert rec["mismatch"] == "gaussian"
    assert rec["offsets"] == {"l0_db": 2.0, "path_loss_exponent": 0.3, "wall_loss_db": 1.5}
    ch = FinkChannel()
    assert rec["true"] == pytest.approx({"l0_dbm": -45.0 + 2.0,
                                         "path_loss_exponent": ch.path_loss_exponent + 0.3,
                                         "wall_loss_db": 3.0 + 1.5})
    assert (rec["shadowing_db"], rec["correlation_distance"], rec["fast_fading"]) == (4.0, 2.0, 0.0)
    poly = TrueWorld(PolynomialChannel(), fink_world().shadow, WorldDraw("gaussian", 2.0, 0.3, 1.5), 0.05)
    true = poly.record()["true"]
    assert set(true) == {"path_loss_exponent", "wall_loss_db"}  # the polynomial model has no L0
    assert true["wall_loss_db"] == pytest.approx(PolynomialChannel().wall_loss_db + 1.5)


def test_a_world_without_mismatch_records_zero_offsets_and_the_model_as_true():
    world = fink_world(draw=WorldDraw())
    rec = world.record()
    assert rec["mismatch"] == "none"
    assert rec["offsets"] == {"l0_db": 0.0, "path_loss_exponent": 0.0, "wall_loss_db": 0.0}
    ch = world.channel
    assert rec["true"] == {"l0_dbm": ch.l0_dbm, "path_loss_exponent": ch.path_loss_exponent,
                           "wall_loss_db": ch.wall_loss_db}


def test_a_drawn_world_cannot_be_changed_by_the_systems_that_meet_it():
    """Every system of a trial meets the same world: its draw and its fading are frozen."""
    world = fink_world()
    with pytest.raises(AttributeError):
        world.draw = WorldDraw()  # type: ignore[misc]
    with pytest.raises(AttributeError):
        world.fast_std = 0.5  # type: ignore[misc]


def test_strong_fading_on_weak_links_keeps_the_success_a_probability():
    """A far link (a polynomial channel reaches rate 0) under strong fading: the success is
    clipped to [0, 1] on every link and round, not only where the mean is high."""
    channel = PolynomialChannel(l=1.0, u=6.0)
    shadow = ShadowingField.create(4, 0.0, 2.0, np.random.default_rng(3))
    world = TrueWorld(channel, shadow, WorldDraw(), 0.3)
    rng = np.random.default_rng(2)
    states = [world.links(formation(), rng) for _ in range(50)]
    assert any((s.mean + s.fading < 0).any() for s in states)  # the clip has work to do
    assert all(s.success.min() >= 0.0 and s.success.max() <= 1.0 for s in states)


def test_the_mismatch_offsets_are_zero_mean(tee):
    """The world departs from the model both ways: a biased draw (a mean of 1 sd, say) would
    make every trial's building systematically worse or better than the model."""
    world = gaussian(tee, l0_std_db=3.0, path_loss_exponent_std=0.3, wall_loss_std_db=2.0)
    rng = np.random.default_rng(11)
    draws = [draw_mismatch(world, rng) for _ in range(600)]
    offsets = np.array([[d.l0_offset_db / 3.0, d.exponent_offset / 0.3] for d in draws])
    assert np.abs(offsets.mean(axis=0)).max() < 0.15  # 600 draws: sd of the mean 0.04
    assert offsets.std(axis=0) == pytest.approx([1.0, 1.0], rel=0.1)


def test_a_draw_and_a_link_state_are_frozen():
    import dataclasses

    with pytest.raises(dataclasses.FrozenInstanceError):
        WorldDraw().l0_offset_db = 1.0  # type: ignore[misc]
    state = fink_world().links(formation(), np.random.default_rng(0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.success = state.mean  # type: ignore[misc]
