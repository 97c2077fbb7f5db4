"""The true channel of the simulated world: shadowing that belongs to places, plus fast fading.

The planner and the controllers only know a channel *model* (its mean and variance). The
simulated world needs a *realisation*: the packet success probability each link actually has.
It is built in two layers.

1. **Shadowing** ``S_ij`` in dB, added to the model's path loss (``extra_loss_db``). It is a
   zero-mean Gaussian random field over the *pair of places* ``z = (x_i, x_j)`` in R^4, with
   standard deviation ``sigma_db`` and the squared-exponential covariance

       cov(S(z), S(z')) = sigma^2 exp(-|z - z'|^2 / (2 L^2)),   L = correlation_distance,

   so moving one end of a link by d decorrelates it as ``exp(-d^2 / (2 L^2))`` (about 0.61 at
   d = L, 0.01 at 3 L). It is a property of places, not of robots or time: one field serves all
   links of the team, so the same two positions always give the same loss within a run (a
   patrol revisiting a place sees the same link again) and only the seed changes it.

   The field is drawn with random Fourier features (Rahimi & Recht 2007):
   ``f(z) = sqrt(2 / M) sum_m cos(w_m . z + b_m)`` with ``w_m ~ N(0, I / L^2)`` (the spectral
   density of the squared-exponential kernel) and ``b_m ~ U[0, 2 pi)``. Its covariance over seeds
   is exactly the kernel, and its value at any single point has variance exactly 1; M = 128
   features make each realisation close to Gaussian (a sum of 128 independent terms). A link is
   unordered, so the field is symmetrised as

       g(x_i, x_j) = (f(x_i, x_j) + f(x_j, x_i)) / sqrt(2 + 2 exp(-|x_i - x_j|^2 / L^2)),

   which is smooth (unlike evaluating on a sorted pair, which jumps when two robots swap order)
   and has variance exactly 1 at every pair (the denominator is the standard deviation of the
   sum: f(z) and f(swap z) are correlated by exp(-2 |x_i - x_j|^2 / (2 L^2))). For links longer
   than ~2 L the cross terms vanish and the correlation of g is the kernel's.

   Evaluation is two small matrix products: with ``A = x W_a^T + b`` and ``B = x W_b^T``,
   ``cos(A_i + B_j) = cos A_i cos B_j - sin A_i sin B_j``, so all N^2 pairs cost
   ``O(N M)`` trigonometric calls and an ``(N, M) x (M, N)`` product.

2. **Fast fading**: zero-mean Gaussian noise of std ``fast_fading`` added to the shadowed mean
   success probability, independent per ordered link (i -> j and j -> i are separate
   transmissions) and per draw; the result is clipped to [0, 1]. The simulator draws it once per
   motion step, so it is constant over the 2-3 packet slots of a step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.channel import ChannelModel

DEFAULT_FEATURES = 128


@dataclass(frozen=True, eq=False)
class ShadowingField:
    """A realisation of spatially correlated, symmetric log-normal shadowing (dB).

    Build it with :meth:`create`; the arrays are the random Fourier features and are not
    modified afterwards.

    Attributes:
        n: team size the field is used for (checked by :meth:`loss_db`).
        sigma_db: standard deviation of the shadowing, dB.
        correlation_distance: length L of the squared-exponential kernel, metres.
        frequencies: (2, 2M) frequencies, 1/m: columns ``:M`` apply to the first end of a link
            (the first two components of w_m), columns ``M:`` to the second end.
        phase: (2M,) phases, radians: b_m for the first M columns, 0 for the rest.
    """

    n: int
    sigma_db: float
    correlation_distance: float
    frequencies: FloatArray
    phase: FloatArray

    @classmethod
    def create(
        cls,
        n: int,
        sigma_db: float,
        correlation_distance: float,
        rng: np.random.Generator,
        features: int = DEFAULT_FEATURES,
    ) -> ShadowingField:
        """Draw a shadowing field.

        Args:
            n: number of robots (rows of the formations it will be evaluated on).
            sigma_db: shadowing standard deviation, dB (0 gives no shadowing).
            correlation_distance: kernel length L, metres (> 0).
            rng: the only source of randomness.
            features: number M of random Fourier features.

        Returns:
            The field; evaluate it with :meth:`loss_db`.

        Raises:
            ValueError: on a negative sigma, a non-positive length or feature count.
        """
        if sigma_db < 0.0 or not math.isfinite(sigma_db):
            raise ValueError(f"sigma_db must be finite and >= 0, got {sigma_db}")
        if correlation_distance <= 0.0 or not math.isfinite(correlation_distance):
            raise ValueError(f"correlation_distance must be finite and > 0, got {correlation_distance}")
        if features < 1 or n < 1:
            raise ValueError(f"need n >= 1 and features >= 1, got n={n}, features={features}")
        w = rng.normal(0.0, 1.0 / correlation_distance, size=(features, 4))
        b = rng.uniform(0.0, 2.0 * math.pi, size=features)
        return cls(
            n=n,
            sigma_db=float(sigma_db),
            correlation_distance=float(correlation_distance),
            frequencies=np.ascontiguousarray(np.concatenate([w[:, :2], w[:, 2:]]).T),
            phase=np.concatenate([b, np.zeros(features)]),
        )

    @property
    def features(self) -> int:
        """Number M of random Fourier features."""
        return int(self.phase.shape[0]) // 2

    def loss_db(self, positions: FloatArray) -> FloatArray:
        """Shadowing loss of every link of a formation, dB.

        Args:
            positions: (n, 2) robot positions, metres.

        Returns:
            (n, n) symmetric matrix with a zero diagonal; pass it to
            ``ChannelModel.matrices(positions, extra_loss_db=...)``.

        Raises:
            ValueError: if positions is not (n, 2).
        """
        x = np.asarray(positions, dtype=np.float64)
        if x.shape != (self.n, 2):
            raise ValueError(f"positions must have shape ({self.n}, 2), got {x.shape}")
        out = np.zeros((self.n, self.n), dtype=np.float64)
        if self.sigma_db == 0.0 or self.n < 2:
            return out
        m = self.features
        theta = x @ self.frequencies + self.phase  # (n, 2M): [w_a . x_i + b | w_b . x_i]
        c, s = np.cos(theta), np.sin(theta)
        # cos(A_i + B_j) = cos A_i cos B_j - sin A_i sin B_j, summed over features.
        f = c[:, :m] @ c[:, m:].T - s[:, :m] @ s[:, m:].T  # f(x_i, x_j) * sqrt(M / 2)
        diff = x[:, None, :] - x[None, :, :]
        d2 = np.einsum("ijk,ijk->ij", diff, diff)
        scale = self.sigma_db * math.sqrt(2.0 / m)
        out[:] = scale * (f + f.T) / np.sqrt(2.0 + 2.0 * np.exp(-d2 / self.correlation_distance**2))
        np.fill_diagonal(out, 0.0)
        return out


def shadowed_mean(channel: ChannelModel, positions: FloatArray, shadow: ShadowingField) -> FloatArray:
    """Mean success probability of every link with this world's shadowing, no fast fading.

    Args:
        channel: the mission's channel model.
        positions: (N, 2) formation.
        shadow: the world's shadowing field.

    Returns:
        (N, N) symmetric matrix in [0, 1] with a zero diagonal.
    """
    x = np.asarray(positions, dtype=np.float64)
    mean, _ = channel.matrices(x, shadow.loss_db(x))
    return np.asarray(mean, dtype=np.float64)


def true_success(
    channel: ChannelModel,
    positions: FloatArray,
    shadow: ShadowingField,
    fast_std: float,
    rng: np.random.Generator,
) -> FloatArray:
    """Draw the packet success probability every link has right now.

    ``p_ij = clip(mean_ij(positions, shadowing) + e_ij, 0, 1)`` with ``e_ij ~ N(0, fast_std^2)``
    independent per ordered pair and per call; the diagonal is 0.

    Args:
        channel: the mission's channel model.
        positions: (N, 2) formation.
        shadow: the world's shadowing field.
        fast_std: standard deviation of the fast fading on p (>= 0).
        rng: the only source of randomness (not used when fast_std is 0).

    Returns:
        (N, N) matrix in [0, 1]; not symmetric when fast_std > 0.

    Raises:
        ValueError: on a negative fast_std.
    """
    if fast_std < 0.0 or not math.isfinite(fast_std):
        raise ValueError(f"fast_std must be finite and >= 0, got {fast_std}")
    p = shadowed_mean(channel, positions, shadow)
    if fast_std > 0.0:
        p = p + rng.normal(0.0, fast_std, size=p.shape)
    p = np.clip(p, 0.0, 1.0)
    np.fill_diagonal(p, 0.0)
    return p
