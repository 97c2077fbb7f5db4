"""The messages robots exchange (core/control/messages.py): what survives logs and builders."""

from __future__ import annotations

import json
from dataclasses import FrozenInstanceError

import numpy as np
import pytest

from commsnav.core.control.messages import (
    CoordinatorCommand,
    NeighbourMessage,
    Outgoing,
    PositionReport,
    RoutingFields,
)
from commsnav.core.control.received import ReceivedMessage


def test_a_two_flow_message_round_trips_through_json_with_its_shapes() -> None:
    """Protects: alpha reshaped by N instead of K (rows and flows mixed), lam flattened wrong,
    the sender or time lost, numpy scalars that json cannot write."""
    alpha = np.arange(8, dtype=np.float64).reshape(4, 2) / 8.0  # N = 4 robots, K = 2 flows
    m = NeighbourMessage(np.int64(2), np.float64(3.5), np.array([1.0, -2.0]),
                         np.array([0.25, 0.75]), alpha)
    text = json.dumps(m.to_dict())
    back = NeighbourMessage.from_dict(json.loads(text))
    assert back.sender == 2 and type(back.sender) is int
    assert back.t == 3.5 and type(back.t) is float
    np.testing.assert_array_equal(back.position, [1.0, -2.0])
    np.testing.assert_array_equal(back.lam, [0.25, 0.75])
    assert back.alpha.shape == (4, 2)
    np.testing.assert_array_equal(back.alpha, alpha)
    # a log line written with the row flattened is still read by its K
    flat = dict(json.loads(text), alpha=alpha.ravel().tolist())
    np.testing.assert_array_equal(NeighbourMessage.from_dict(flat).alpha, alpha)


def test_from_fields_builds_float_arrays_and_a_flat_position() -> None:
    """Protects: a position of shape (1, 2) or ints leaking into the message."""
    fields = RoutingFields(lam=np.array([1, 2]), alpha=np.array([[0, 1], [1, 0]]))
    m = NeighbourMessage.from_fields(1, 2, np.array([[3, 4]]), fields)
    assert m.position.shape == (2,) and m.position.dtype == np.float64
    assert m.lam.dtype == np.float64 and m.alpha.dtype == np.float64
    assert isinstance(m.t, float) and m.t == 2.0
    np.testing.assert_array_equal(m.alpha, [[0.0, 1.0], [1.0, 0.0]])


def test_messages_are_frozen() -> None:
    """Protects: a receiver editing a message that the sender (or the log) still holds."""
    report = PositionReport(0, 0.0, np.zeros(2))
    command = CoordinatorCommand(1, 3, np.zeros(2), np.ones(2), np.zeros((2, 1)))
    out = Outgoing(0, None, report)
    received = ReceivedMessage(command, seq=7, rssi_dbm=None, t=1.0)
    neighbour = NeighbourMessage(0, 0.0, np.zeros(2), np.zeros(1), np.zeros((2, 1)))
    for obj, name in [(neighbour, "lam"), (report, "t"), (command, "waypoint"), (out, "destination"),
                      (received, "seq"), (RoutingFields(np.zeros(1), np.zeros((2, 1))), "lam")]:
        with pytest.raises(FrozenInstanceError):
            setattr(obj, name, 1)
