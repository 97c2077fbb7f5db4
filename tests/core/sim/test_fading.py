import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.channel import FinkChannel, PolynomialChannel
from commsnav.core.sim.fading import ShadowingField, shadowed_mean, true_success

L = 2.0
SIGMA = 4.0


def field(n: int, seed: int, sigma: float = SIGMA, length: float = L) -> ShadowingField:
    return ShadowingField.create(n, sigma, length, np.random.default_rng(seed))


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    pos=st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=1, max_size=12),
)
def test_symmetric_zero_diagonal_finite(seed, pos):
    x = np.array(pos, dtype=float)
    s = field(len(x), seed).loss_db(x)
    assert s.shape == (len(x), len(x))
    assert np.all(np.isfinite(s))
    np.testing.assert_allclose(s, s.T, atol=1e-12)
    np.testing.assert_array_equal(np.diag(s), 0.0)


def test_empirical_std_matches_sigma_over_places_and_seeds():
    rng = np.random.default_rng(0)
    vals = []
    for seed in range(300):
        x = rng.uniform(0, 30, size=(6, 2))
        s = field(6, seed).loss_db(x)
        vals.append(s[np.triu_indices(6, 1)])
    v = np.concatenate(vals)
    assert abs(v.mean()) < 0.15 * SIGMA / 2
    assert v.std() == pytest.approx(SIGMA, rel=0.05)


def test_single_realisation_spreads_like_sigma_over_many_places():
    # Ergodic enough: one field, many well-separated places.
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 400, size=(60, 2))
    s = field(60, 7).loss_db(x)[np.triu_indices(60, 1)]
    assert s.std() == pytest.approx(SIGMA, rel=0.15)


def test_correlation_follows_squared_exponential_in_one_endpoint():
    ds = np.array([0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0])
    # One formation: robot 0 at the origin, the others 10 m away, offset by d (long links,
    # so the symmetrisation's cross terms are negligible).
    x = np.array([[0.0, 0.0]] + [[10.0, d] for d in ds])
    samples = np.array([field(len(x), seed).loss_db(x)[0, 1:] for seed in range(1500)])
    corr = np.corrcoef(samples.T)[0]
    expected = np.exp(-(ds**2) / (2 * L**2))
    np.testing.assert_allclose(corr, expected, atol=0.07)
    assert np.all(np.diff(corr[:6]) < 0)  # decreasing with distance
    assert np.all(np.abs(corr[ds >= 3 * L]) < 0.07)  # ~0 beyond 3 L


def test_same_places_same_value_regardless_of_time_or_robot_order():
    f = field(4, 3)
    x = np.array([[0.0, 0.0], [5.0, 1.0], [9.0, -2.0], [3.0, 7.0]])
    first = f.loss_db(x)
    # Move away and come back: the loss is a function of the places only.
    f.loss_db(x + 13.0)
    np.testing.assert_array_equal(f.loss_db(x), first)
    perm = np.array([2, 0, 3, 1])
    np.testing.assert_allclose(f.loss_db(x[perm]), first[np.ix_(perm, perm)], atol=1e-12)


def test_seed_changes_the_field_and_same_seed_reproduces_it():
    x = np.array([[0.0, 0.0], [5.0, 1.0], [9.0, -2.0]])
    np.testing.assert_array_equal(field(3, 11).loss_db(x), field(3, 11).loss_db(x))
    assert not np.allclose(field(3, 11).loss_db(x), field(3, 12).loss_db(x))


def test_field_is_smooth_when_robots_swap_order():
    # A sorted-pair construction would jump when the x order of two robots flips.
    f = field(2, 5)
    xs = np.linspace(-0.01, 0.01, 21)
    vals = [f.loss_db(np.array([[0.0, 0.0], [x, 3.0]]))[0, 1] for x in xs]
    assert np.max(np.abs(np.diff(vals))) < 0.05


def test_zero_sigma_and_bad_arguments():
    x = np.array([[0.0, 0.0], [5.0, 1.0]])
    np.testing.assert_array_equal(field(2, 0, sigma=0.0).loss_db(x), 0.0)
    with pytest.raises(ValueError):
        ShadowingField.create(2, -1.0, L, np.random.default_rng(0))
    with pytest.raises(ValueError):
        ShadowingField.create(2, 1.0, 0.0, np.random.default_rng(0))
    with pytest.raises(ValueError):
        field(3, 0).loss_db(x)


def test_shadowing_enters_the_model_as_extra_loss():
    ch = FinkChannel()
    x = np.array([[0.0, 0.0], [8.0, 0.0], [4.0, 6.0]])
    f = field(3, 9)
    expected, _ = ch.matrices(x, f.loss_db(x))
    np.testing.assert_array_equal(shadowed_mean(ch, x, f), expected)
    p = true_success(ch, x, f, 0.0, np.random.default_rng(0))
    np.testing.assert_array_equal(p, np.clip(expected, 0, 1))
    positive_loss = f.loss_db(x)[0, 1] > 0
    assert (expected[0, 1] < ch.matrices(x)[0][0, 1]) == positive_loss


def test_true_success_is_clipped_and_has_zero_diagonal():
    ch = PolynomialChannel()
    x = np.array([[0.0, 0.0], [1.0, 0.0], [10.5, 0.0], [40.0, 0.0]])
    p = true_success(ch, x, field(4, 1, sigma=0.0), 1.0, np.random.default_rng(2))
    assert p.min() >= 0.0 and p.max() <= 1.0
    np.testing.assert_array_equal(np.diag(p), 0.0)
    draws = np.array([true_success(ch, x, field(4, 1), 0.5, np.random.default_rng(s)) for s in range(50)])
    off = draws[:, ~np.eye(4, dtype=bool)]
    assert np.any(off == 0.0) and np.any(off == 1.0)
    with pytest.raises(ValueError):
        true_success(ch, x, field(4, 1), -0.1, np.random.default_rng(0))


def test_fast_fading_is_independent_per_direction_and_draw():
    ch = FinkChannel()
    x = np.array([[0.0, 0.0], [8.0, 0.0]])
    f = field(2, 4, sigma=0.0)
    rng = np.random.default_rng(3)
    a, b = true_success(ch, x, f, 0.05, rng), true_success(ch, x, f, 0.05, rng)
    assert a[0, 1] != a[1, 0]
    assert a[0, 1] != b[0, 1]


def test_mean_over_seeds_is_the_model_mean_when_sigma_small():
    ch = FinkChannel()
    x = np.array([[0.0, 0.0], [8.0, 0.0], [4.0, 9.0]])  # means ~0.53, ~0.4: far from the clips
    model, _ = ch.matrices(x)
    draws = [
        true_success(ch, x, field(3, seed, sigma=0.1), 0.05, np.random.default_rng(10_000 + seed))
        for seed in range(2000)
    ]
    np.testing.assert_allclose(np.mean(draws, axis=0), model, atol=0.005)


@pytest.mark.parametrize("place", [(0.0, 0.0), (17.0, -4.0)])
@pytest.mark.parametrize(("d_over_l", "length"), [(0.3, L), (0.7, L), (3.0, L), (0.7, 5.0)])
def test_every_link_length_and_place_has_zero_mean_and_sigma(place, d_over_l, length):
    """Stationarity: at the origin as elsewhere, for two robots closer than the correlation
    distance as for far ones, the loss over trials has mean 0 and std sigma (guards the random
    phases and the normalisation of the symmetrised field, at two kernel lengths)."""
    x = np.array([place, (place[0] + d_over_l * length, place[1])])
    v = np.array([field(2, seed, length=length).loss_db(x)[0, 1] for seed in range(1500)])
    assert abs(v.mean()) < 0.1 * SIGMA
    assert v.std() == pytest.approx(SIGMA, rel=0.06)


def test_a_field_of_one_feature_is_allowed():
    one = ShadowingField.create(3, SIGMA, L, np.random.default_rng(0), features=1)
    assert one.features == 1 and np.isfinite(one.loss_db(np.eye(3, 2))).all()


def test_bad_field_arguments_are_refused():
    with pytest.raises(ValueError, match="features"):
        ShadowingField.create(3, SIGMA, L, np.random.default_rng(0), features=0)
    with pytest.raises(ValueError, match="shape"):
        field(3, 0).loss_db(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="shape"):
        field(3, 0).loss_db(np.zeros((3, 3)))


def test_a_one_db_field_spreads_by_one_db():
    """sigma_db 1 is a field like any other (a test of sigma 0 alone let ``sigma == 1`` pass as
    "no shadowing")."""
    x = np.array([[0.0, 0.0], [3.0, 1.0]])
    v = np.array([field(2, seed, sigma=1.0).loss_db(x)[0, 1] for seed in range(1500)])
    assert v.std() == pytest.approx(1.0, rel=0.06)


def test_field_arguments_at_their_bounds():
    """A short correlation distance (under 1 m) is a valid field; a negative one, an empty
    team, and a formation of the wrong shape are refused, also for a field without shadowing."""
    short = ShadowingField.create(2, SIGMA, 0.5, np.random.default_rng(0))
    assert short.loss_db(np.array([[0.0, 0.0], [1.0, 0.0]]))[0, 1] != 0.0
    with pytest.raises(ValueError, match="correlation_distance"):
        ShadowingField.create(2, SIGMA, -2.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="n >= 1"):
        ShadowingField.create(0, SIGMA, L, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"positions must have shape"):
        field(3, 0, sigma=0.0).loss_db(np.zeros((2, 2)))


def test_a_field_is_frozen():
    import dataclasses

    f = field(2, 0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        f.sigma_db = 0.0  # type: ignore[misc]
