"""The fixed-step, seeded simulation loop (no threads, no sleeping).

Every ``dt`` the world moves the robots by their held velocity commands, the true channel is
drawn, and the packet network carries traffic for the slots of that step. Every
``1 / controller.rate_hz`` seconds the team (one of the three systems) runs one round: each
robot's controller step, with messages carried over the same true channel. The loop is a
generator of :class:`Tick` records, one per round, so the caller decides what to log; its
return value is the run's :class:`~commsnav.core.metrics.RunOutcome`. :func:`run_to_end`
drives it with a callback per tick.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from commsnav.core.arrays import BoolArray, FloatArray, IntArray
from commsnav.core.metrics import FlowStatistics, RunOutcome, flow_statistics, path_length
from commsnav.core.mission import Mission
from commsnav.core.mission.task import resolve_task, start_progress, update_progress
from commsnav.core.mission.team import flow_labels, routing_spec
from commsnav.core.sim.events import EventState, resolve_events, update_events
from commsnav.core.sim.fading import ShadowingField, true_success
from commsnav.core.sim.network import DEFAULT_QUEUE_CAP, PacketNetwork, SlidingRate, slots_between
from commsnav.core.sim.world import NO_CONTACT, World


@dataclass(frozen=True)
class TeamOutput:
    """What a system decides in one round.

    Attributes:
        velocity: (N, 2) velocity commands, held until the next round.
        alpha: (N, N, K) routing time shares the radios use until the next round.
        margins: (N, K) the margin a_i^k each robot believes (eq. 1).
        waypoint: (N,) index of each robot's current waypoint.
    """

    velocity: FloatArray
    alpha: FloatArray
    margins: FloatArray
    waypoint: IntArray


class Team(Protocol):
    """One of the three systems: a round of every robot's controller."""

    def round(
        self,
        t: float,
        positions: FloatArray,
        alive: BoolArray,
        p_true: FloatArray,
        rng: np.random.Generator,
    ) -> TeamOutput:
        """Run one round at time ``t`` given the world's true positions and channel."""
        ...


@dataclass(frozen=True, kw_only=True)
class Tick:
    """One logged instant: the world and the team at a controller round (N robots, K flows).

    Attributes:
        t: simulated time, s.
        positions: (N, 2) true positions, m.
        waypoint: (N,) index of each robot's current waypoint.
        speed: (N,) commanded speed after the world's limits (0 while stalled or failed), m/s.
        stalled: (N,) robots whose motors are stalled by an event.
        failed: (N,) robots that failed for good (no motion, no radio).
        rates: (K,) delivered rate at each flow's destination over the sliding window,
            normalised like a_min.
        margins: (N, K) the margin a_i^k each robot believes (eq. 1).
        alpha: (N, N, K) routing shares the radios use until the next round.
        notices: texts of the events that fired since the previous tick.
        collisions: contacts counted so far in the run.
    """

    t: float
    positions: FloatArray
    waypoint: IntArray
    speed: FloatArray
    stalled: BoolArray
    failed: BoolArray
    rates: FloatArray
    margins: FloatArray
    alpha: FloatArray
    notices: tuple[str, ...]
    collisions: int


Simulation = Generator[Tick, None, RunOutcome]


def run_to_end(run: Simulation, on_tick: Callable[[Tick], None] | None = None) -> RunOutcome:
    """Drive a simulation to its end, handing every tick to ``on_tick``.

    Args:
        run: the generator :func:`simulate` returns.
        on_tick: called with each :class:`Tick` as it comes (logging, collecting).

    Returns:
        The run's outcome.
    """
    while True:
        try:
            tick = next(run)
        except StopIteration as stop:
            outcome: RunOutcome = stop.value
            return outcome
        if on_tick is not None:
            on_tick(tick)


def simulate(
    mission: Mission,
    team: Team,
    rng: np.random.Generator,
    duration: float | None = None,
    linger: float = 0.0,
) -> Simulation:
    """Run a mission with a team until the task is done (plus ``linger`` s) or time runs out.

    Args:
        mission: the mission (map, robots, channel, simulation parameters, events).
        team: the system under test.
        rng: the only source of randomness (shadowing, fading, packets, messages).
        duration: simulated seconds at most (default: the mission's).
        linger: seconds to keep running after the task is done.

    Yields:
        One :class:`Tick` per controller round.

    Returns:
        The run's outcome.
    """
    sim = mission.spec.simulation
    duration = sim.duration if duration is None else duration
    n = len(mission.ids)
    spec = routing_spec(mission)
    k = len(spec.flows)
    channel = mission.channel()
    world = World(
        mission.map,
        np.array([r.radius for r in mission.spec.robots]),
        np.array([r.max_speed for r in mission.spec.robots]),
    )
    shadow = ShadowingField.create(n, sim.shadowing_db, sim.correlation_distance, rng)
    network = PacketNetwork(n, [(f.source, f.destination) for f in spec.flows], DEFAULT_QUEUE_CAP, rng)
    window = SlidingRate(max(1, int(round(sim.window * sim.packet_rate))), k)
    events = resolve_events(mission)
    event_state = EventState.initial(len(events))
    task = resolve_task(mission)
    progress = start_progress(task)

    dt = sim.dt
    round_every = max(1, int(round(1.0 / (mission.spec.controller.rate_hz * dt))))
    x = mission.starts.copy()
    contact = NO_CONTACT
    collisions = 0
    stalled = np.zeros(n, dtype=bool)
    failed = np.zeros(n, dtype=bool)
    p_true = true_success(channel, x, shadow, sim.fast_fading, rng)
    out: TeamOutput | None = None
    times: list[float] = []
    rates: list[FloatArray] = []
    task_track: list[FloatArray] = []
    notices: list[str] = []
    steps = int(np.ceil(duration / dt - 1e-9))
    labels = flow_labels(mission)
    t = 0.0
    for step in range(steps + 1):
        t = step * dt
        event_state, stalled, failed, fired = update_events(events, event_state, t, x)
        notices.extend(f.text for f in fired)
        progress = update_progress(task, progress, t, x)
        if step % round_every == 0:
            out = team.round(t, x, ~failed, p_true, rng)
            speed = np.where(
                stalled | failed, 0.0, np.minimum(np.linalg.norm(out.velocity, axis=1), world.max_speed)
            )
            rate_now = window.rate()
            times.append(t)
            rates.append(rate_now)
            task_track.append(x[task.robots[0]].copy())
            yield Tick(
                t=t,
                positions=x.copy(),
                waypoint=out.waypoint,
                speed=speed,
                stalled=stalled,
                failed=failed,
                rates=rate_now,
                margins=out.margins,
                alpha=out.alpha,
                notices=tuple(notices),
                collisions=collisions,
            )
            notices = []
        if step == steps or (progress.done and t >= progress.done_at + linger):
            break
        assert out is not None
        x, contact, new = world.step(x, out.velocity, dt, stalled | failed, contact)
        collisions += new
        if (step + 1) % round_every == 0 or step + 1 == steps:
            # the true channel is redrawn at the round rate: fast fading is i.i.d. per round
            p_true = true_success(channel, x, shadow, sim.fast_fading, rng)
        slots = slots_between(t, t + dt, sim.packet_rate)
        delivered = network.advance(out.alpha, p_true, ~failed, slots)
        window.push(delivered, slots)

    t_arr = np.asarray(times)
    r_arr = np.asarray(rates).reshape(len(times), k)
    stats: tuple[FlowStatistics, ...] = tuple(
        flow_statistics(t_arr, r_arr[:, i], spec.flows[i].a_min, sim.window, labels[i]) for i in range(k)
    )
    return RunOutcome(
        task_done=progress.done,
        time_to_goal=float(progress.done_at),
        duration=float(t),
        collisions=collisions,
        sensing_distance=path_length(np.asarray(task_track)),
        flows=stats,
    )
