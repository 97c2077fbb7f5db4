"""One claim of the paper, as the checks in ``claims`` and ``patrol_claims`` report it."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from commsnav.runlog.reader import TrialLog


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and what the runs say about it."""

    id: str
    section: str
    claim: str
    paper: str
    measured: str
    criterion: str
    holds: bool | None

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON."""
        return asdict(self)


def missing(cid: str, section: str, claim: str, paper: str, why: str) -> Claim:
    return Claim(cid, section, claim, paper, f"not measured: {why}", "-", None)


def a_min(trials: list[TrialLog]) -> float:
    return float(trials[0].a_min[0])
