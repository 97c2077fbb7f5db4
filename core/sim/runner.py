"""The fixed-step, seeded simulation loop (no threads, no sleeping).

Every ``dt`` the robots' kinematics propose a move from their held velocity commands and the
world keeps the valid ones; the radio medium carries the slots of that step (the data and the
control frames). Every ``1 / controller.rate_hz`` seconds the true channel is redrawn and the
team (one of the three systems) runs one round: each robot's controller step on the position
it believes and the messages it received, its new messages handed to the transport. The loop
is a generator of :class:`Tick` records, one per round, so the caller decides what to log; its
return value is the run's :class:`~commsnav.core.metrics.RunOutcome`. :func:`run_to_end`
drives it with a callback per tick.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from commsnav.core.arrays import BoolArray, FloatArray, IntArray
from commsnav.core.control.messages import Outgoing
from commsnav.core.control.received import ReceivedMessage
from commsnav.core.metrics import (
    FlowFrames,
    FlowStatistics,
    RunOutcome,
    flow_statistics,
    path_length,
    rate_unit,
)
from commsnav.core.mission import Mission
from commsnav.core.mission.task import resolve_task, start_progress, update_progress
from commsnav.core.mission.team import flow_labels, flow_loads, flow_payloads, routing_spec
from commsnav.core.sim.bodies import Localisation, make_bodies
from commsnav.core.sim.events import EventState, resolve_events, update_events
from commsnav.core.sim.network import FlowLedger, StreamWindow, slots_between
from commsnav.core.sim.radio import MediumCounters
from commsnav.core.sim.transport import build_network
from commsnav.core.sim.truth import TrueWorld
from commsnav.core.sim.world import NO_CONTACT, World


@dataclass(frozen=True)
class TeamOutput:
    """What a system decides in one round.

    Attributes:
        velocity: (N, 2) velocity commands, held until the next round.
        alpha: (N, N, K) routing time shares the radios use until the next round.
        margins: (N, K) the margin a_i^k each robot believes (eq. 1).
        waypoint: (N,) index of each robot's current waypoint.
        outbox: the control messages the robots (and a coordinator) send this round.
    """

    velocity: FloatArray
    alpha: FloatArray
    margins: FloatArray
    waypoint: IntArray
    outbox: tuple[Outgoing, ...] = ()


class Team(Protocol):
    """One of the three systems: a round of every robot's controller."""

    def round(
        self,
        t: float,
        positions: FloatArray,
        alive: BoolArray,
        inboxes: Sequence[Sequence[ReceivedMessage]],
    ) -> TeamOutput:
        """Run one round at time ``t``.

        Args:
            t: simulated time, s.
            positions: (N, 2) where each robot believes it is (its localisation).
            alive: (N,) robots that have not failed.
            inboxes: per robot, the control messages it received since the last round.
        """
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
        rates: (K,) each flow's rate over the sliding window, in the unit of its a_min: a
            stream's delivered share (delivered over offered frames), a backlogged flow's
            delivered packets per slot.
        delivered_fps: (K,) frames per second delivered at each destination over the window.
        offered_fps: (K,) frames per second offered at each source over the window (a
            backlogged source: the packets that left it).
        margins: (N, K) the margin a_i^k each robot believes (eq. 1).
        alpha: (N, N, K) routing shares the radios use until the next round.
        notices: texts of the events that fired since the previous tick.
        collisions: contacts counted so far in the run.
        medium: the radio medium's per-robot counters so far (zeros with the ideal medium).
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
    medium: MediumCounters
    delivered_fps: FloatArray | None = None
    offered_fps: FloatArray | None = None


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
    world: TrueWorld | None = None,
) -> Simulation:
    """Run a mission with a team until the task is done (plus ``linger`` s) or time runs out.

    Args:
        mission: the mission (map, robots, channel, simulation parameters, events).
        team: the system under test.
        rng: the only source of randomness (world, fading, medium, messages).
        duration: simulated seconds at most (default: the mission's).
        linger: seconds to keep running after the task is done.
        world: the trial's true world, if the caller drew it (``TrueWorld.create(mission,
            rng)`` with the same generator, to record it); drawn here otherwise.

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
    max_speed = np.array([r.max_speed for r in mission.spec.robots])
    world_map = World(mission.map, np.array([r.radius for r in mission.spec.robots]), max_speed)
    truth = TrueWorld.create(mission, rng) if world is None else world
    medium, transport = build_network(mission, truth, rng)
    bodies = make_bodies(sim.kinematics, mission.starts, max_speed)
    loads = tuple(None if x is None else x / sim.packet_rate for x in flow_loads(mission))
    ledger = medium.ledger
    ledger.set_sources(loads, rng, flow_payloads(mission))
    window = StreamWindow(max(1, int(round(sim.window * sim.packet_rate))), loads, sim.packet_rate)
    events = resolve_events(mission)
    event_state = EventState.initial(len(events))
    task = resolve_task(mission)
    progress = start_progress(task)

    dt = sim.dt
    round_every = max(1, int(round(1.0 / (mission.spec.controller.rate_hz * dt))))
    localisation = Localisation(sim.localisation, n, round_every * dt)
    x = mission.starts.copy()
    contact = NO_CONTACT
    collisions = 0
    stalled = np.zeros(n, dtype=bool)
    failed = np.zeros(n, dtype=bool)
    links = truth.links(x, rng)
    medium.set_links(links)
    out: TeamOutput | None = None
    times: list[float] = []
    rates: list[FloatArray] = []
    fps: list[FloatArray] = []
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
            inboxes = transport.collect(links, ~failed, rng)
            out = team.round(t, localisation.believed(x, rng), ~failed, inboxes)
            transport.send([m for m in out.outbox if not failed[m.sender]], t)
            speed = np.where(
                stalled | failed, 0.0, np.minimum(np.linalg.norm(out.velocity, axis=1), max_speed)
            )
            rate_now = window.rate()
            times.append(t)
            rates.append(rate_now)
            fps.append(window.delivered_fps())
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
                medium=medium.counters(),
                delivered_fps=fps[-1],
                offered_fps=window.offered_fps(),
            )
            notices = []
        if step == steps or (progress.done and t >= progress.done_at + linger):
            break
        assert out is not None
        frozen = stalled | failed
        proposed = bodies.propose(x, out.velocity, dt, frozen)
        x, contact, new = world_map.settle(x, proposed, frozen, contact)
        bodies.commit(np.all(x == proposed, axis=1))
        collisions += new
        if (step + 1) % round_every == 0 or step + 1 == steps:
            # the true channel is redrawn at the round rate: fast fading is i.i.d. per round
            links = truth.links(x, rng)
            medium.set_links(links)
        slots = slots_between(t, t + dt, sim.packet_rate)
        before = ledger.generated
        delivered = medium.advance(out.alpha, ~failed, slots, t)
        window.push(delivered, ledger.generated - before, slots)

    t_arr = np.asarray(times)
    r_arr = np.asarray(rates).reshape(len(times), k)
    f_arr = np.asarray(fps).reshape(len(times), k)
    units = [rate_unit(f.load_fps) for f in mission.spec.flows]
    stats: tuple[FlowStatistics, ...] = tuple(
        flow_statistics(t_arr, r_arr[:, i], spec.flows[i].a_min, sim.window, labels[i], units[i], f_arr[:, i])
        for i in range(k)
    )
    return RunOutcome(
        task_done=progress.done,
        time_to_goal=float(progress.done_at),
        duration=float(t),
        collisions=collisions,
        sensing_distance=path_length(np.asarray(task_track)),
        flows=stats,
        frames=flow_frames(ledger, labels, tuple(f.load_fps for f in mission.spec.flows)),
    )


def flow_frames(
    ledger: FlowLedger, labels: Sequence[str], loads: Sequence[float | str]
) -> tuple[FlowFrames, ...]:
    """What the ledger says became of every flow's frames (run.json's ``outcome.frames``)."""
    queued, dropped = ledger.queues.sum(axis=0), ledger.dropped.sum(axis=0)
    lost, generated = ledger.lost.sum(axis=0), ledger.generated
    delivered, refused = ledger.delivered, ledger.source_dropped
    return tuple(
        FlowFrames(labels[f], loads[f], int(generated[f]), int(delivered[f]), int(queued[f]), int(dropped[f]),
                   int(refused[f]), int(lost[f]))
        for f in range(ledger.k)
    )
