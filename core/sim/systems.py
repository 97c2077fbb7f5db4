"""The three systems of the paper as simulated teams: hybrid, centralized, distributed.

* ``hybrid`` (section 3.3): the global plan once, then only local communication; every robot
  runs :func:`commsnav.core.control.controller.step` on the messages it heard.
* ``centralized`` (section 3.1): the plan executed with synchronised waypoints by a
  coordinator that sees every robot (an ideal link to it, as a motion-capture and wired
  testbed gives) and the planner's routing.
* ``distributed`` (section 3.2): no global plan; the same controller as the hybrid one given
  only the final formation as its goal, so it must find its way by the navigation function.

Messages between robots cross the simulated channel: robot j hears robot i's broadcast of a
round with the link's true success probability.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from commsnav.core.arrays import BoolArray, FloatArray
from commsnav.core.control import centralized as central
from commsnav.core.control.configs import WaypointSchedule, controller_configs
from commsnav.core.control.controller import ControllerConfig, ControllerState, start_state, step
from commsnav.core.control.dual_routing import network_margins
from commsnav.core.control.messages import NeighbourMessage
from commsnav.core.mission import Mission
from commsnav.core.mission.team import routing_spec
from commsnav.core.sim.runner import Team, TeamOutput

SystemName = Literal["hybrid", "centralized", "distributed"]
SYSTEMS: tuple[SystemName, ...] = ("hybrid", "centralized", "distributed")


def deliver(
    outboxes: Sequence[NeighbourMessage | None], p: FloatArray, alive: BoolArray, rng: np.random.Generator
) -> list[list[NeighbourMessage]]:
    """Carry every broadcast to every other robot with the link's success probability."""
    n = len(outboxes)
    heard = rng.random((n, n)) < p
    inboxes: list[list[NeighbourMessage]] = [[] for _ in range(n)]
    for i, msg in enumerate(outboxes):
        if msg is None or not alive[i]:
            continue
        for j in np.flatnonzero(heard[i] & alive).tolist():
            if j != i:
                inboxes[j].append(msg)
    return inboxes


class LocalTeam:
    """Hybrid or distributed: every robot runs its own controller on what it hears."""

    def __init__(self, configs: list[ControllerConfig]) -> None:
        self.configs = configs
        self.states: list[ControllerState] = [start_state(c) for c in configs]
        self.outboxes: list[NeighbourMessage | None] = [None] * len(configs)

    def round(
        self,
        t: float,
        positions: FloatArray,
        alive: BoolArray,
        p_true: FloatArray,
        rng: np.random.Generator,
    ) -> TeamOutput:
        """Deliver last round's broadcasts, then run every alive robot's controller step."""
        n = len(self.configs)
        inboxes = deliver(self.outboxes, p_true, alive, rng)
        k = self.configs[0].flows.a_min.shape[0]
        velocity = np.zeros((n, 2))
        alpha = np.zeros((n, n, k))
        margins = np.zeros((n, k))
        waypoint = np.zeros(n, dtype=np.int64)
        for i, config in enumerate(self.configs):
            if not alive[i]:
                self.outboxes[i] = None
                waypoint[i] = self.states[i].curator.index
                continue
            self.states[i], velocity[i], self.outboxes[i] = step(
                config, self.states[i], t, positions[i], inboxes[i]
            )
            alpha[i] = self.states[i].routing.alpha
            margins[i] = self.states[i].routing.margin
            waypoint[i] = self.states[i].curator.index
        return TeamOutput(velocity, alpha, margins, waypoint)


class CentralizedTeam:
    """Synchronised waypoints from a coordinator, routing from the planner."""

    def __init__(self, mission: Mission, waypoints: WaypointSchedule) -> None:
        self.plan = central.CentralPlan(waypoints.formations, waypoints.alphas)
        self.delta = mission.spec.controller.delta
        self.max_speed = [r.max_speed for r in mission.spec.robots]
        self.static = [r.is_static for r in mission.spec.robots]
        n, k = waypoints.alphas.shape[1], waypoints.alphas.shape[3]
        self.coordinator = central.CoordinatorState()
        self.states = [central.central_initial(i, x, n, k) for i, x in enumerate(mission.starts)]
        spec = routing_spec(mission)
        self._destinations = np.array([f.destination for f in spec.flows])
        self._matrices = mission.channel().matrices

    def round(
        self,
        t: float,
        positions: FloatArray,
        alive: BoolArray,
        p_true: FloatArray,
        rng: np.random.Generator,
    ) -> TeamOutput:
        """One round of global coordination, then every robot's step on its command."""
        self.coordinator, commands = central.coordinator_step(
            self.plan, self.coordinator, positions, self.delta
        )
        n = len(self.states)
        k = self.plan.alphas.shape[3]
        velocity = np.zeros((n, 2))
        alpha = np.zeros((n, n, k))
        for i in range(n):
            if not alive[i]:
                continue
            self.states[i], v, _ = central.central_step(
                self.states[i], t, positions[i], [commands[i]], self.max_speed[i]
            )
            velocity[i] = 0.0 if self.static[i] else v
            alpha[i] = self.states[i].alpha
        mean, _ = self._matrices(positions)
        # what the coordinator believes each robot's margin is (eq. 1, model means)
        margins = network_margins(alpha, mean, self._destinations)
        waypoint = np.full(n, self.coordinator.waypoint, dtype=np.int64)
        return TeamOutput(velocity, alpha, margins, waypoint)


def make_team(system: SystemName, mission: Mission, waypoints: WaypointSchedule) -> Team:
    """Build the team of a system from the mission and the plan's waypoints."""
    if system == "hybrid":
        return LocalTeam(controller_configs(mission, waypoints))
    if system == "distributed":
        return LocalTeam(controller_configs(mission, waypoints.final()))
    if system == "centralized":
        return CentralizedTeam(mission, waypoints)
    raise ValueError(f"unknown system {system!r}")
