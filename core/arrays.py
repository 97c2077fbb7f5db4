"""The numpy array types used across commsnav, named once.

Shapes are documented where the arrays are used: a formation is ``(N, 2)``, a rate matrix
``(N, N)``, a routing ``(N, N, K)``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

__all__ = ["BoolArray", "FloatArray", "IntArray"]
