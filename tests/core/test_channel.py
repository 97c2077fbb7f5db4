import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.channel import FinkChannel, PolynomialChannel, wall_crossings

D = np.array([2, 5, 8, 10, 12, 15, 20, 25, 30], dtype=float)
# Field notes section 1, the thesis parameters (L0 -53 dBm, n 2.52, N0 -70 dBm, sigma_F2 40).
MEAN = [1.000, 0.812, 0.534, 0.418, 0.338, 0.259, 0.182, 0.138, 0.110]
VAR_DELTA = [0.0, 0.103, 0.105, 0.076, 0.053, 0.033, 0.017, 0.010, 0.006]
VAR_SAT = [0.003, 0.008, 0.013, 0.016, 0.018, 0.020, 0.024, 0.026, 0.028]


def test_fink_matches_field_notes_table():
    mean, var = FinkChannel().rate_of(D, np.zeros_like(D))
    np.testing.assert_allclose(mean, MEAN, atol=6e-4)
    np.testing.assert_allclose(var, VAR_DELTA, atol=1e-3)
    _, var_sat = FinkChannel(variance="saturating").rate_of(D, np.zeros_like(D))
    np.testing.assert_allclose(var_sat, VAR_SAT, atol=6e-4)


def test_fink_never_reaches_zero_and_polynomial_does():
    mean, _ = FinkChannel().rate_of(np.array([40.0]), np.zeros(1))
    assert mean[0] > 0.05
    poly = PolynomialChannel(l=3.0, u=18.0)
    m, v = poly.rate_of(np.array([1.0, 3.0, 10.5, 18.0, 25.0]), np.zeros(5))
    np.testing.assert_allclose(m, [1.0, 1.0, 0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(v, [0.0, 0.0, 0.04, 0.0, 0.0], atol=1e-12)


def test_wall_crossings_against_shapely():
    from shapely.geometry import LineString

    rng = np.random.default_rng(3)
    walls = rng.uniform(0, 10, size=(12, 4))
    pos = rng.uniform(0, 10, size=(9, 2))
    counts = wall_crossings(pos, walls, np.ones(len(walls)))
    lines = [LineString([w[:2], w[2:]]) for w in walls]
    for i in range(9):
        for j in range(9):
            if i == j:
                assert counts[i, j] == 0
                continue
            seg = LineString([pos[i], pos[j]])
            assert counts[i, j] == sum(seg.intersects(w) for w in lines)


formations = st.integers(2, 7).flatmap(
    lambda n: st.lists(
        st.tuples(st.floats(0, 30), st.floats(0, 30)), min_size=n, max_size=n
    )
)
models = st.sampled_from([
    FinkChannel(), FinkChannel(variance="saturating"), FinkChannel(l0_dbm=-43.0),
    PolynomialChannel(), PolynomialChannel(l=1.0, u=8.0, var_max=0.1),
])


@settings(max_examples=150, deadline=None)
@given(formations, models)
def test_matrices_are_symmetric_rates_with_zero_diagonal(points, model):
    mean, var = model.matrices(np.array(points))
    assert np.allclose(mean, mean.T) and np.allclose(var, var.T)
    assert np.all(np.diag(mean) == 0) and np.all(np.diag(var) == 0)
    assert np.all((mean >= 0) & (mean <= 1)) and np.all(var >= 0)


@settings(max_examples=150, deadline=None)
@given(st.floats(0.1, 40), st.floats(0.0, 10), models)
def test_monotone_in_distance_and_never_higher_through_walls(d, extra, model):
    d2 = np.array([d, d + extra])
    m, _ = model.rate_of(d2, np.zeros(2))
    assert m[1] <= m[0] + 1e-12
    walled = type(model)(**{**model.__dict__, "wall_loss_db": 6.0})
    m_wall, _ = walled.rate_of(np.array([d]), np.array([1.0]))
    assert m_wall[0] <= m[0] + 1e-12


def test_batch_equals_single():
    rng = np.random.default_rng(0)
    walls = np.array([[5.0, -1.0, 5.0, 11.0]])
    model = FinkChannel(wall_loss_db=6.0, walls=walls, wall_weights=np.ones(1))
    forms = rng.uniform(0, 10, size=(20, 5, 2))
    mean_b, var_b = model.matrices_batch(forms)
    for b in range(20):
        mean, var = model.matrices(forms[b])
        np.testing.assert_allclose(mean_b[b], mean)
        np.testing.assert_allclose(var_b[b], var)


@pytest.mark.parametrize("model", [FinkChannel, PolynomialChannel])
def test_a_wall_between_two_robots_costs_rate(model):
    walls = np.array([[5.0, -1.0, 5.0, 1.0]])
    open_ = model()
    walled = model(wall_loss_db=8.0, walls=walls, wall_weights=np.ones(1))
    pos = np.array([[0.0, 0.0], [9.0, 0.0], [0.0, 5.0]])
    m0, _ = open_.matrices(pos)
    m1, _ = walled.matrices(pos)
    assert m1[0, 1] < m0[0, 1]
    assert m1[0, 2] == pytest.approx(m0[0, 2])


budgets = st.sampled_from([
    FinkChannel(), FinkChannel(l0_dbm=-43.0, path_loss_exponent=3.0), FinkChannel(wall_loss_db=6.0),
    PolynomialChannel(), PolynomialChannel(l=1.0, u=8.0, path_loss_exponent=3.1, wall_loss_db=5.0),
])


@settings(max_examples=120, deadline=None)
@given(st.floats(0.2, 40), st.integers(0, 3), st.floats(0.0, 12.0), budgets)
def test_the_rate_at_a_links_own_snr_is_its_rate(d, walls, extra, model):
    """The medium's interference rule rests on mean_at_sinr(SNR) == rate_of: a wrong half-rate
    distance, noise floor or log in either half would give every interference-free link of the
    simulated medium another rate than the planner's model."""
    dist, crossed = np.array([d]), np.array([float(walls)])
    snr = 10.0 ** (model.snr_db(dist, crossed, extra) / 10.0)
    mean, _ = model.rate_of(dist, crossed, extra)
    np.testing.assert_allclose(model.mean_at_sinr(snr), mean, atol=1e-9)


def test_polynomial_half_rate_distance_has_the_m1_half_rate_snr():
    """d50 = (l + u) / 2 sits at 10 log10(erfinv(0.5)^2) = -6.43 dB, and every 10 n dB of SNR
    is a decade of distance (the log-distance budget of the class docstring)."""
    poly = PolynomialChannel(l=2.0, u=12.0, path_loss_exponent=3.0)
    snr = poly.snr_db(np.array([7.0, 70.0, 0.7]), np.zeros(3))
    np.testing.assert_allclose(snr, [-6.430792869575641, -36.430792869575641, 23.569207130424359], atol=1e-9)
    half = FinkChannel().mean_at_sinr(np.array([10 ** (-0.6430792869575641)]))[0]
    assert half == pytest.approx(0.5, abs=1e-9)


@pytest.mark.parametrize("walls,extra", [(1.0, 0.0), (2.0, 0.0), (0.0, 7.5), (1.0, 3.0)])
def test_polynomial_wall_loss_is_an_effective_distance(walls, extra):
    """A loss of L dB stretches the distance by 10^(L / (10 n)): the rate behind walls (or an
    extra loss) equals the rate in free space at that distance."""
    n, wall_db = 2.52, 6.0
    poly = PolynomialChannel(wall_loss_db=wall_db, path_loss_exponent=n)
    d = np.array([4.0, 6.0, 9.0])
    behind, _ = poly.rate_of(d, np.full(3, walls), extra)
    stretched = d * 10.0 ** ((wall_db * walls + extra) / (10.0 * n))
    free, _ = poly.rate_of(stretched, np.zeros(3))
    np.testing.assert_allclose(behind, free, atol=1e-12)
    assert np.all(behind < poly.rate_of(d, np.zeros(3))[0])
