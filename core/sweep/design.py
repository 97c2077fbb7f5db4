"""The points of a sweep: every combination of a grid, or a seeded random design.

A sweep point is one design point (a value for every parameter) and one replicate of it;
each point gets its own plan (seed ``seed + replicate``) and its trials. Points are numbered
design point by design point: with replicates R, point ``d * R + r``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from commsnav.core.sweep.spec import ParameterRange, SweepSpec

DESIGN_STREAM = 1  # SeedSequence([seed, DESIGN_STREAM]) draws a random design


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep.

    Attributes:
        index: the point's number (its directory is ``point-NNN``).
        design: which design point it replicates.
        replicate: which replicate (0 .. replicates - 1).
        seed: the seed of its plan and trials (``seed + replicate``).
        values: key path -> value, in the order of the sweep file's parameters.
    """

    index: int
    design: int
    replicate: int
    seed: int
    values: Mapping[str, Any]


def grid_size(spec: SweepSpec) -> int:
    """How many design points a grid has (the product of the list lengths)."""
    return math.prod(len(v) if isinstance(v, list) else 1 for v in spec.parameters.values())


def design_values(spec: SweepSpec) -> list[dict[str, Any]]:
    """Each design point's values: the grid (first parameter slowest), or the random draws."""
    keys = list(spec.parameters)
    if spec.design == "grid":
        lists = [v if isinstance(v, list) else [] for v in spec.parameters.values()]
        return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*lists)]
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, DESIGN_STREAM]))
    count = spec.samples or 0
    return [{k: _draw(spec.parameters[k], rng) for k in keys} for _ in range(count)]


def _draw(choice: list[Any] | ParameterRange, rng: np.random.Generator) -> Any:
    if isinstance(choice, list):
        return choice[int(rng.integers(len(choice)))]
    if choice.log:
        return float(math.exp(rng.uniform(math.log(choice.low), math.log(choice.high))))
    return float(rng.uniform(choice.low, choice.high))


def sweep_points(spec: SweepSpec) -> list[SweepPoint]:
    """Every point of the sweep: design points times replicates."""
    return [
        SweepPoint(d * spec.replicates + r, d, r, spec.seed + r, values)
        for d, values in enumerate(design_values(spec))
        for r in range(spec.replicates)
    ]
