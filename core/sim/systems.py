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
from dataclasses import dataclass
from typing import Literal

import numpy as np

from commsnav.core.arrays import BoolArray, FloatArray
from commsnav.core.control import centralized as central
from commsnav.core.control.controller import ControllerConfig, ControllerState, start_state, step
from commsnav.core.control.dual_routing import DualParams, local_flows, network_margins
from commsnav.core.control.messages import NeighbourMessage
from commsnav.core.control.navigation import NavParams
from commsnav.core.control.rates import LinkRates
from commsnav.core.maps import nearest_wall
from commsnav.core.mission import Mission
from commsnav.core.sim.runner import TeamOutput
from commsnav.core.team import routing_spec

SystemName = Literal["hybrid", "centralized", "distributed"]
SYSTEMS: tuple[SystemName, ...] = ("hybrid", "centralized", "distributed")


@dataclass(frozen=True)
class Waypoints:
    """A plan as the systems use it: times, formations and routing per waypoint."""

    times: FloatArray  # (W,)
    formations: FloatArray  # (W, N, 2)
    alphas: FloatArray  # (W, N, N, K)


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


def controller_configs(mission: Mission, waypoints: Waypoints) -> list[ControllerConfig]:
    """Every robot's controller configuration from the mission and its waypoints."""
    spec = routing_spec(mission)
    ctl = mission.spec.controller
    planner = mission.spec.planner
    channel = mission.channel()
    rates = LinkRates(channel.links)
    walls = mission.map.walls

    def wall_fn(x: FloatArray) -> tuple[float, FloatArray]:
        return nearest_wall(walls, x)

    configs = []
    for i, robot in enumerate(mission.spec.robots):
        nav = NavParams(
            kappa=ctl.kappa,
            e=ctl.tolerance_e,
            clearance=robot.radius + planner.clearance,
            separation=planner.safe_distance,
            v_max=robot.max_speed,
        )
        configs.append(
            ControllerConfig(
                index=i,
                n=spec.n,
                flows=local_flows(spec.flows, i),
                waypoints=waypoints.formations[:, i, :],
                times=waypoints.times,
                delta=ctl.delta,
                static=robot.is_static,
                nav=nav,
                dual=DualParams(),
                rates=rates,
                walls=wall_fn,
            )
        )
    return configs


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

    def __init__(self, mission: Mission, waypoints: Waypoints) -> None:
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


def make_team(system: SystemName, mission: Mission, waypoints: Waypoints) -> LocalTeam | CentralizedTeam:
    """Build the team of a system from the mission and the plan's waypoints."""
    if system == "hybrid":
        return LocalTeam(controller_configs(mission, waypoints))
    if system == "distributed":
        final = Waypoints(waypoints.times[-1:] * 0.0, waypoints.formations[-1:], waypoints.alphas[-1:])
        return LocalTeam(controller_configs(mission, final))
    if system == "centralized":
        return CentralizedTeam(mission, waypoints)
    raise ValueError(f"unknown system {system!r}")
