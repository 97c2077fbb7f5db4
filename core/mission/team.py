"""Bridges from a Mission (ids, YAML options) to the index-based models of core."""

from __future__ import annotations

from commsnav.core.metrics import flow_label
from commsnav.core.mission.model import Mission
from commsnav.core.routing import Flow, RoutingSpec


def routing_spec(mission: Mission) -> RoutingSpec:
    """The mission's robust routing problem (eq. 4-6) with index-based flows.

    The routing solves all flows with one confidence level: the strictest (highest) of the
    flows' confidences, so every flow holds with at least the probability it asked for.
    """
    flows = tuple(
        Flow(mission.index(f.source), mission.index(f.destination), float(f.a_min))
        for f in mission.spec.flows
    )
    confidence = max(f.confidence for f in mission.spec.flows)
    return RoutingSpec(
        n=len(mission.ids),
        flows=flows,
        confidence=confidence,
        receive_bound=mission.spec.routing.receive_bound,
    )


def flow_labels(mission: Mission) -> tuple[str, ...]:
    """Column labels of the mission's flows, e.g. ``("sensing_ap",)``."""
    return tuple(flow_label(f.source, f.destination) for f in mission.spec.flows)


def flow_names(mission: Mission) -> tuple[str, ...]:
    """Readable flow names, e.g. ``("sensing -> ap",)``."""
    return tuple(f"{f.source} -> {f.destination}" for f in mission.spec.flows)


def flow_loads(mission: Mission) -> tuple[float | None, ...]:
    """Frames per second each flow's source offers, None for a backlogged (``saturate``) source."""
    return tuple(None if f.load_fps == "saturate" else float(f.load_fps) for f in mission.spec.flows)


def flow_payloads(mission: Mission) -> tuple[int, ...]:
    """Data bytes per frame of each flow (the radio's data bytes per frame unless stated)."""
    frame = mission.spec.simulation.medium.max_payload
    return tuple(frame if f.payload_bytes is None else int(f.payload_bytes) for f in mission.spec.flows)
