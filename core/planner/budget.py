"""The planner's time budget: a deadline on a clock that is passed in.

Every stage of the planner asks a :class:`Budget` whether it may go on, instead of reading
the wall clock itself, so tests can drive the planner with a fake clock (as
``drivers/radio.py`` takes ``clock=``). A stage that stops because its deadline passed says
so with :meth:`Budget.expired` (``stage=``), and the budget remembers it: the plan's
statistics list those stages, and a plan is reproducible from its seed exactly when that list
is empty (a stage cut short by the clock depends on how fast the machine was).

Checking the budget often also keeps the planner interruptible: Python delivers Ctrl-C
(KeyboardInterrupt) only between bytecodes, and the loops that check the budget run Python
code every few milliseconds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

Clock = Callable[[], float]


class Budget:
    """A deadline on a clock; sub-budgets share the record of stages that ran out.

    Attributes:
        clock: the time source, seconds (default :func:`time.monotonic`).
        start: the clock's reading when the (root) budget began.
        deadline: the clock reading after which the work must stop.
        hits: stages that stopped on their deadline, in order (shared with sub-budgets).
    """

    def __init__(self, limit: float, clock: Clock = time.monotonic, *,
                 start: float | None = None, deadline: float | None = None,
                 hits: list[str] | None = None) -> None:
        """Start a budget of ``limit`` seconds now (or as given by ``start``/``deadline``)."""
        self.clock = clock
        self.start = clock() if start is None else start
        self.deadline = self.start + limit if deadline is None else deadline
        self.hits: list[str] = [] if hits is None else hits

    @property
    def limit(self) -> float:
        """Seconds from the start to the deadline."""
        return self.deadline - self.start

    def now(self) -> float:
        """The clock's reading."""
        return self.clock()

    def elapsed(self) -> float:
        """Seconds since the start."""
        return self.clock() - self.start

    def remaining(self) -> float:
        """Seconds left (negative once past the deadline)."""
        return self.deadline - self.clock()

    def expired(self, stage: str | None = None) -> bool:
        """Whether the deadline has passed; if so and ``stage`` is given, record it once."""
        late = self.clock() > self.deadline
        if late and stage is not None and stage not in self.hits:
            self.hits.append(stage)
        return late

    def share(self, fraction: float) -> Budget:
        """A sub-budget ending after ``fraction`` of the time left (never after this one)."""
        now = self.clock()
        left = self.deadline - now
        end = self.deadline if not math.isfinite(left) and fraction >= 1.0 else (
            now + fraction * left if math.isfinite(left) else math.inf)
        return Budget(0.0, self.clock, start=self.start, deadline=min(end, self.deadline),
                      hits=self.hits)

    def until(self, deadline: float) -> Budget:
        """A sub-budget ending at ``deadline`` (clock reading), or at this one's, if earlier."""
        return Budget(0.0, self.clock, start=self.start, deadline=min(deadline, self.deadline),
                      hits=self.hits)

    def seconds(self, limit: float) -> Budget:
        """A sub-budget of ``limit`` seconds from now (never after this one)."""
        return self.until(self.clock() + limit)
