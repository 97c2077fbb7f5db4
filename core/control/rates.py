"""Link-rate models with gradients in the robot's position, for the navigation function.

A :class:`RateModel` gives ``R_ij`` and ``R_ji`` between a robot at ``x`` and the others, and
their gradients in ``x`` (the communication obstacle of eq. 7 moves with the robot through
them). :class:`LinkRates` is what the controller uses: one vectorised channel call per round.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from commsnav.core.arrays import FloatArray

MatricesFn = Callable[[FloatArray], tuple[FloatArray, FloatArray]]


class RateModel:
    """Rates between a robot at ``x`` (2,) and ``others`` (M, 2), with gradients in ``x``."""

    def rates(self, x: FloatArray, others: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return ``(R_out, R_in)``, shape (M,) each."""
        raise NotImplementedError

    def gradients(self, x: FloatArray, others: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return ``(d R_out / d x, d R_in / d x)``, shape (M, 2) each."""
        raise NotImplementedError

    def rates_and_gradients(
        self, x: FloatArray, others: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(R_out, R_in, dR_out/dx, dR_in/dx)`` in one go (models may share the work)."""
        r_out, r_in = self.rates(x, others)
        g_out, g_in = self.gradients(x, others)
        return r_out, r_in, g_out, g_in

    def variances_and_gradients(
        self, x: FloatArray, others: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(V_out, V_in, dV_out/dx, dV_in/dx)``: the links' rate variances (robust eq. 7)."""
        raise NotImplementedError(f"{type(self).__name__} has no rate variances")


@dataclass(frozen=True)
class ChannelRates(RateModel):
    """Rates from a channel's ``matrices`` callable, gradient by central differences.

    Attributes:
        matrices: ``positions (M, 2) -> (mean (M, M), var (M, M))``.
        h: Finite-difference step [m].
    """

    matrices: MatricesFn
    h: float = 1.0e-4

    def rates(self, x: FloatArray, others: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return ``(R_out, R_in)``, shape (M,) each."""
        return self._pair(x, others, 0)

    def gradients(self, x: FloatArray, others: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return ``(d R_out / d x, d R_in / d x)``, shape (M, 2) each."""
        return _differences(lambda p: self._pair(p, others, 0), x, others.shape[0], self.h)

    def variances_and_gradients(
        self, x: FloatArray, others: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(V_out, V_in, dV_out/dx, dV_in/dx)`` by the same central differences."""
        v_out, v_in = self._pair(x, others, 1)
        g_out, g_in = _differences(lambda p: self._pair(p, others, 1), x, others.shape[0], self.h)
        return v_out, v_in, g_out, g_in

    def _pair(self, x: FloatArray, others: FloatArray, which: int) -> tuple[FloatArray, FloatArray]:
        """Row and column of the robot in ``matrices`` (``which`` 0: means, 1: variances)."""
        m = self.matrices(np.vstack([np.reshape(x, (1, 2)), others]))[which]
        return m[0, 1:], m[1:, 0]


def _differences(
    pair: Callable[[FloatArray], tuple[FloatArray, FloatArray]], x: FloatArray, m: int, h: float
) -> tuple[FloatArray, FloatArray]:
    """Central differences in ``x`` of both halves of ``pair(x)``, (M, 2) each."""
    g_out, g_in = np.zeros((m, 2)), np.zeros((m, 2))
    for axis in range(2):
        step = np.zeros(2)
        step[axis] = h
        (o_p, i_p), (o_m, i_m) = pair(x + step), pair(x - step)
        g_out[:, axis] = (o_p - o_m) / (2.0 * h)
        g_in[:, axis] = (i_p - i_m) / (2.0 * h)
    return g_out, g_in


LinksFn = Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]


@dataclass(frozen=True)
class LinkRates(RateModel):
    """Reciprocal rates from a channel's ``links(points, others)``, one call for everything.

    The same central differences as :class:`ChannelRates`, but the robot's position and its
    four displaced copies are evaluated against the others in a single vectorised call, and
    only the robot's own links are computed (not the whole formation's).

    Attributes:
        links: ``points (P, 2), others (M, 2) -> (mean (P, M), var (P, M))``.
        h: Finite-difference step [m].
    """

    links: LinksFn
    h: float = 1.0e-4

    def rates(self, x: FloatArray, others: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return ``(R_out, R_in)``, shape (M,) each."""
        mean, _ = self.links(np.reshape(x, (1, 2)), others)
        return mean[0], mean[0].copy()

    def gradients(self, x: FloatArray, others: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return ``(d R_out / d x, d R_in / d x)``, shape (M, 2) each."""
        _, _, g, g_in = self.rates_and_gradients(x, others)
        return g, g_in

    def rates_and_gradients(
        self, x: FloatArray, others: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(R_out, R_in, dR_out/dx, dR_in/dx)`` from one call of five points."""
        mean, _ = self._five(x, others)
        return _central(mean, self.h)

    def variances_and_gradients(
        self, x: FloatArray, others: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(V_out, V_in, dV_out/dx, dV_in/dx)`` from one call of five points."""
        _, var = self._five(x, others)
        return _central(var, self.h)

    def _five(self, x: FloatArray, others: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``links`` at the robot and its four displaced copies (5, M) each."""
        return self.links(np.reshape(x, (1, 2)) + _stencil(self.h), others)


@functools.lru_cache(maxsize=8)
def _stencil(h: float) -> FloatArray:
    """The offsets of the robot and its four displaced copies (read-only, shared)."""
    offsets = np.array([[0.0, 0.0], [h, 0.0], [-h, 0.0], [0.0, h], [0.0, -h]])
    offsets.flags.writeable = False
    return offsets


def _central(
    values: FloatArray, h: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Reciprocal value and central-difference gradient from five rows (robot, +x, -x, +y, -y)."""
    g = np.empty((values.shape[1], 2))
    np.subtract(values[1], values[2], out=g[:, 0])
    np.subtract(values[3], values[4], out=g[:, 1])
    g /= 2.0 * h
    return values[0], values[0].copy(), g, g.copy()


@dataclass(frozen=True)
class EvaluatedRates(RateModel):
    """Rates and gradients already evaluated at the robot's current position.

    A controller that needs a robot's links for its routing anyway evaluates them once (with
    :meth:`RateModel.rates_and_gradients`) and hands them to the navigation function in this
    form; it answers for that position and those others only. ``variances`` holds
    :meth:`RateModel.variances_and_gradients` when the robust communication obstacle needs them.
    """

    r_out: FloatArray
    r_in: FloatArray
    g_out: FloatArray
    g_in: FloatArray
    variances: tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None = None

    def rates(self, x: FloatArray, others: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return the stored ``(R_out, R_in)``."""
        return self.r_out, self.r_in

    def gradients(self, x: FloatArray, others: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return the stored gradients."""
        return self.g_out, self.g_in

    def variances_and_gradients(
        self, x: FloatArray, others: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Return the stored ``(V_out, V_in, dV_out/dx, dV_in/dx)`` (if evaluated)."""
        if self.variances is None:
            return super().variances_and_gradients(x, others)
        return self.variances


@dataclass(frozen=True)
class DistanceRates(RateModel):
    """Reciprocal rates ``R(d)`` with the exact derivative ``dR/dd`` (free-space models).

    Attributes:
        rate: ``d (M,) -> R (M,)``.
        slope: ``d (M,) -> dR/dd (M,)``.
    """

    rate: Callable[[FloatArray], FloatArray]
    slope: Callable[[FloatArray], FloatArray]

    def rates(self, x: FloatArray, others: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return ``(R_out, R_in)``, shape (M,) each."""
        r = self.rate(np.linalg.norm(others - x, axis=1))
        return r, r.copy()

    def gradients(self, x: FloatArray, others: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return ``(d R_out / d x, d R_in / d x)``, shape (M, 2) each."""
        diff = x - others
        d = np.maximum(np.linalg.norm(diff, axis=1), 1.0e-9)
        g = (self.slope(d) / d)[:, None] * diff
        return g, g.copy()
