"""The sweep file's schema: a base mission, the parameters to vary, the design, the trials.

Validated like a mission file (pydantic v2, unknown keys rejected, errors with key paths and
did-you-mean); ``commsnav schema --sweep`` prints it as JSON Schema and ``docs/sweep.md``
explains it. Checks that need more than one field live in :func:`commsnav.core.sweep.loader.check_sweep`.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import ConfigDict, Field

from commsnav.core.sim.systems import SystemName
from commsnav.core.strict_model import NumbersModel

MAX_POINTS = 100_000  # design points (times replicates) a sweep may have
# seeds are signed 64-bit integers (simulate --seed); seed + replicates - 1 must be one too
SEED_MAX = 2**63 - 1 - 1000


class _Strict(NumbersModel):  # numeric fields refuse booleans
    model_config = ConfigDict(extra="forbid", frozen=True)


class ParameterRange(_Strict):
    """A range a random design draws a parameter from, uniformly."""

    low: float = Field(description="Smallest value.")
    high: float = Field(description="Largest value.")
    log: bool = Field(default=False, description="Uniform in log(value) (both ends must be > 0).")


class SweepSpec(_Strict):
    """A sweep file."""

    name: str = Field(default="", description="A name for tables and the report (default: the file's).")
    description: str = ""
    mission: str = Field(
        min_length=1,
        description="Base mission: a file relative to the sweep file, or the name of a bundled mission.",
    )
    parameters: dict[str, list[Any] | ParameterRange] = Field(
        min_length=1,
        description=(
            "Key path in the mission (flows.0.a_min, channel.l0_dbm, planner.margin) -> the values "
            "to try (a list), or for a random design a range {low, high, log}."
        ),
    )
    design: Literal["grid", "random"] = Field(
        default="grid",
        description="grid: every combination of the values; random: `samples` points drawn with `seed`.",
    )
    samples: int | None = Field(default=None, ge=1, le=MAX_POINTS, description="Points of a random design.")
    systems: list[SystemName] = Field(default=["hybrid"], min_length=1, description="Systems to run.")
    trials: int = Field(default=10, ge=1, le=10_000, description="Trials per point and system.")
    seed: int = Field(
        default=0, ge=0, le=SEED_MAX,
        description="Seed of the design, the plans and the trials (as commsnav simulate --seed).",
    )
    replicates: int = Field(
        default=1, ge=1, le=1000,
        description="Plans per design point, with seeds seed, seed + 1, ... (each with its own trials).",
    )
    duration: float | None = Field(
        default=None, gt=0.0, description="Simulated seconds at most per trial (default: the mission's)."
    )
