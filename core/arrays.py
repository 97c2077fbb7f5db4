"""The numpy array types used across commsnav, named once.

Shapes are documented where the arrays are used: a formation is ``(N, 2)``, a rate matrix
``(N, N)``, a routing ``(N, N, K)``.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

__all__ = ["BoolArray", "FloatArray", "IntArray", "length"]


def length(vector: FloatArray) -> float:
    """Euclidean length of a 1-D vector: ``np.linalg.norm``'s ``sqrt(v . v)`` without its dispatch.

    The same operations as ``np.linalg.norm(vector)`` (a dot product, a correctly rounded
    square root), so the same bits, at a fraction of the cost for the 2-vectors of a robot.
    """
    return math.sqrt(float(vector.dot(vector)))
