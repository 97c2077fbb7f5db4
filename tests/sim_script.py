"""A scripted team for the simulation loop's tests (a test driver, not a system).

It commands chosen velocities (or steers one robot to a goal), broadcasts a position report
from every robot every round, and records what the loop hands it: the time, the believed
positions, the alive robots and the inboxes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from commsnav.core.control.messages import Outgoing, PositionReport
from commsnav.core.sim.runner import TeamOutput, run_to_end, simulate

N, K = 3, 1  # lab-tee: ap, relay, scout; one flow scout -> ap
AP, RELAY, SCOUT = 0, 1, 2


@dataclass
class Script:
    """Holds a velocity per robot (or steers one robot to a goal) and broadcasts every round."""

    velocity: np.ndarray
    alpha: np.ndarray = field(default_factory=lambda: np.zeros((N, N, K)))
    goal: tuple[int, np.ndarray] | None = None
    calls: list = field(default_factory=list)

    def round(self, t, positions, alive, inboxes):
        self.calls.append((t, positions.copy(), alive.copy(), [list(b) for b in inboxes]))
        v = self.velocity.copy()
        if self.goal is not None:
            robot, target = self.goal
            v[robot] = target - positions[robot]
        outbox = tuple(Outgoing(i, None, PositionReport(i, t, positions[i].copy())) for i in range(N))
        return TeamOutput(v, self.alpha, np.zeros((N, K)), np.zeros(N, dtype=np.int64), outbox)


def run(mission, team, duration, seed=0, linger=None, world=None):
    ticks = []
    extra = {} if linger is None else {"linger": linger}  # None: simulate's default
    sim = simulate(mission, team, np.random.default_rng(seed), duration, world=world, **extra)
    return ticks, run_to_end(sim, ticks.append)


def still():
    return np.zeros((N, 2))
