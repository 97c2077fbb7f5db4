"""Chance-constrained robust routing (paper section 3.1, eq. 4-6).

* :mod:`.spec`: the problem and its result (:class:`Flow`, :class:`RoutingSpec`,
  :class:`RoutingResult`, :class:`RoutingOutcome`); imports no solver.
* :mod:`.solver`: the Clarabel hot path (:class:`RoutingSolver`, :func:`feasible_batch`).
* :mod:`.checks`: the cheap exact checks (cut bound, tree certificate) and margin helpers.
* :mod:`.oracle`: the same problem stated literally in cvxpy (imported on first use; cvxpy is
  a test dependency).

The names of :mod:`.spec` are imported here; the solver's names are loaded on first access
(``from commsnav.core.routing import RoutingSolver`` works), so code that needs only a
:class:`Flow`, such as the robot's controller, does not load Clarabel.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from commsnav.core.routing.spec import (
    FEAS_TOL,
    SLACK_CAP,
    Binding,
    Flow,
    RoutingOutcome,
    RoutingResult,
    RoutingSpec,
    failed_result,
)

if TYPE_CHECKING:
    from commsnav.core.routing.solver import RoutingSolver, RoutingStats, feasible_batch

_SOLVER_NAMES = frozenset({"RoutingSolver", "RoutingStats", "feasible_batch"})

__all__ = [
    "FEAS_TOL",
    "SLACK_CAP",
    "Binding",
    "Flow",
    "RoutingOutcome",
    "RoutingResult",
    "RoutingSolver",
    "RoutingSpec",
    "RoutingStats",
    "failed_result",
    "feasible_batch",
]


def __getattr__(name: str) -> Any:
    """Load the solver's names on first use (PEP 562)."""
    if name in _SOLVER_NAMES:
        return getattr(importlib.import_module("commsnav.core.routing.solver"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
