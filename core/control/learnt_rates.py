"""Link rates learnt on line from what a robot hears (issue 11, item 4).

Every robot broadcasts one neighbour message per round, and its sequence number goes up by one
per broadcast (:class:`~commsnav.core.control.received.ReceivedMessage`). A receiver ``i``
that gets sender ``j``'s message ``s`` after ``s0`` knows that ``j``'s ``s - s0 - 1``
broadcasts in between were lost: every broadcast is a Bernoulli trial of the link ``j -> i``,
whose success probability is the reception ratio ``R_ji`` of paper eq. 1.

Estimate (a Beta update per link with exponential forgetting, docs/missions.md):

* observations: forgotten counts ``h_j`` (broadcasts heard) and ``m_j`` (missed), each
  multiplied by the forgetting factor ``lambda = 1 - 1/M`` per broadcast of ``j``, so they
  hold about the last ``M`` broadcasts (``M`` = the memory, ``controller.rate_memory``
  seconds times ``controller.rate_hz``); in steady state ``h_j + m_j -> M``;
* prior: the channel model's expected reception ratio ``Rbar_ij`` at the robots' current
  positions (what the controller used before, ``controller.rates: model``), with the weight of
  ``w`` broadcasts (``controller.rate_prior`` memories, default 1: ``w = M``) when the link is
  first heard or reset, forgotten like the observations: pseudo-counts as old as the link, so
  after ``n`` broadcasts they weigh ``w lambda^n = w (1 - (h_j + m_j) / M)`` (docs/reproduction.md;
  a prior that kept its weight for ever would hold the estimate halfway between the model and
  the world, however long the robot listens);
* posterior mean ``R_ij = (w_n Rbar_ij + h_j) / (w_n + h_j + m_j)``, in ``[0, 1]`` because it
  is a convex combination of the model's ratio and the observed share. It starts at the
  model's ratio and tends to the world's ``p`` (the windowed reception ratio): after ``k``
  memories the prior's share is about ``e^-k`` (5 % after 3 memories).

The links are reciprocal (the channel model is): what ``i`` hears from ``j`` is its estimate
of ``R_ij`` and ``R_ji`` alike. A sender silent for longer than :data:`RESET_MEMORIES`
memories, or one whose counter jumps that far (a restart), starts again from the prior.
Silence is counted exactly when the next message arrives (its gap); until then every round
without a message from ``j`` counts as one missed broadcast in the estimate (robots broadcast
once a round at the same ``rate_hz``), so a link that goes quiet loses its rate at once
instead of keeping its last value until the next message.

What the count measures besides the link (left as it is, and said here): a message cut into
``F`` frames arrives only if all do, so where messages need more than one frame (large teams,
many flows) the ratio learnt is about ``R^F``. The onboard radio hands the agent every message
that arrived, a sender's newest last (two of a sender's broadcasts in one round, as process
jitter makes them on the robots, are two broadcasts heard, not one heard and one missed).

What moves with the robot between broadcasts is the model: the communication obstacle (eq. 7)
needs ``grad R_ij``, and the estimator gives a level, not a slope. The gradient used is the
model's times ``R_ij / Rbar_ij``: the estimate times the model's log-derivative ``grad log
Rbar``, i.e. the world is taken to scale the model's rate by the learnt factor near the robot.

RSSI (``controller.rssi_prior``, off by default): with it, a neighbour message that carries
its received power (:class:`ReceivedMessage` ``rssi_dbm``; the XBee 802.15.4 firmware reports
it with every RX64 frame) moves that link's prior from the model's ratio at the positions to
the model's ratio at the measured power, ``mean_at_sinr(10^((rssi - N0) / 10))``: the power
says how far the world's path loss departs from the model's (walls, L0), the model says what
reception that power gives. The counts are fused with it exactly as with the positional prior.
It is off by default because the rule of docs/reproduction.md makes the prior the model's
expected ratio, because the simulator reports the link's mean power without measurement
noise (it would hand the robots the world's truth), and because a radio without per-packet
RSSI reports its last ``AT DB`` answer, the power of whatever packet came last.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from commsnav.core.arrays import FloatArray, IntArray
from commsnav.core.control.codec import seq_delta
from commsnav.core.control.messages import NeighbourMessage
from commsnav.core.control.received import ReceivedMessage

RESET_MEMORIES = 3.0  # a gap of this many memories: 95 % forgotten, start again from the prior
RATE_FLOOR = 1.0e-3  # model rates below this scale no gradient (the routing's link_min)


@dataclass(frozen=True)
class LearningParams:
    """How a robot learns its link rates (``controller.rate_memory``, ``rate_prior``).

    Attributes:
        memory: ``M``, the broadcasts the estimator remembers (>= 1).
        prior_weight: ``w``, the model's weight in broadcasts (>= 0).
        ratio_at_dbm: the model's reception ratio at a received power (dBm), when the prior
            follows the messages' RSSI (``controller.rssi_prior``); None: it does not.
    """

    memory: float
    prior_weight: float
    ratio_at_dbm: Callable[[float], float] | None = None

    @classmethod
    def from_mission(
        cls,
        memory_s: float,
        rate_hz: float,
        prior_memories: float,
        ratio_at_dbm: Callable[[float], float] | None = None,
    ) -> LearningParams:
        """From the mission's seconds of memory, its round rate and the prior in memories."""
        m = max(1.0, memory_s * rate_hz)
        return cls(m, prior_memories * m, ratio_at_dbm)

    @property
    def forgetting(self) -> float:
        """``lambda = 1 - 1/M`` per broadcast."""
        return 1.0 - 1.0 / self.memory


@dataclass(frozen=True)
class LinkCounts:
    """What a robot has heard of every other robot's broadcasts.

    Attributes:
        heard: (N,) forgotten count of broadcasts received, per sender.
        missed: (N,) forgotten count of broadcasts missed, per sender.
        newest: (N,) the newest sequence number received, -1 before the first.
        silent: (N,) rounds since that message (0 in the round it arrived).
        power_prior: (N,) the model's ratio at the newest message's RSSI (nan: none, or
            RSSI not used).
    """

    heard: FloatArray
    missed: FloatArray
    newest: IntArray
    silent: IntArray
    power_prior: FloatArray


def start_counts(n: int) -> LinkCounts:
    """Nothing heard yet."""
    return LinkCounts(
        np.zeros(n), np.zeros(n), np.full(n, -1, dtype=np.int64), np.zeros(n, dtype=np.int64),
        np.full(n, np.nan),
    )


def observe(counts: LinkCounts, inbox: Sequence[ReceivedMessage], params: LearningParams) -> LinkCounts:
    """Count the round's neighbour messages and the broadcasts their sequence numbers skipped.

    Called once a round (with an empty inbox too: it counts the round's silence).
    """
    heard, missed, newest = counts.heard.copy(), counts.missed.copy(), counts.newest.copy()
    silent = counts.silent + 1
    power = counts.power_prior.copy()
    lam = params.forgetting
    records = sorted(
        ((r.message.sender, r.seq, r.rssi_dbm) for r in inbox if isinstance(r.message, NeighbourMessage)),
        key=lambda rec: (rec[0], seq_delta(rec[1], int(newest[rec[0]]))),
    )
    for j, seq, rssi in records:
        gap = seq_delta(seq, int(newest[j])) - 1 if newest[j] >= 0 else 0
        if gap < 0:
            continue  # a duplicate or an older message
        if gap > RESET_MEMORIES * params.memory:
            heard[j], missed[j], gap = 0.0, 0.0, 0
        decay = lam**gap
        missed[j] = missed[j] * decay + (1.0 - decay) / (1.0 - lam)  # gap misses (lam < 1)
        heard[j] *= decay
        heard[j] = lam * heard[j] + 1.0
        missed[j] = lam * missed[j]
        newest[j] = seq
        silent[j] = 0
        if params.ratio_at_dbm is not None and rssi is not None and np.isfinite(rssi):
            power[j] = min(1.0, max(0.0, params.ratio_at_dbm(float(rssi))))
    return LinkCounts(heard, missed, newest, silent, power)


def estimate(counts: LinkCounts, model: FloatArray, senders: IntArray, params: LearningParams) -> FloatArray:
    """``R_ij = (w_n Rbar_ij + h_j) / (w_n + h_j + m_j)`` for the ``senders``, given the model's rates.

    ``Rbar_ij`` is the model's rate, or its ratio at the last RSSI where that is used.
    """
    prior = np.minimum(np.maximum(np.asarray(model, dtype=np.float64), 0.0), 1.0)
    measured = counts.power_prior[senders]
    prior = np.where(np.isfinite(measured), measured, prior)
    lam = params.forgetting
    quiet = np.where(counts.newest[senders] >= 0, counts.silent[senders], 0)  # rounds of silence
    decay = lam ** np.minimum(quiet, RESET_MEMORIES * params.memory)
    h = counts.heard[senders] * decay
    m = counts.missed[senders] * decay + (1.0 - decay) / (1.0 - lam)
    # the prior's weight, forgotten like the counts
    w = params.prior_weight * np.minimum(np.maximum(1.0 - (h + m) / params.memory, 0.0), 1.0)
    total = w + h + m
    safe = np.where(total > 0.0, total, 1.0)
    est = np.where(total > 0.0, (w * prior + h) / safe, prior)
    return np.asarray(np.minimum(np.maximum(est, 0.0), 1.0), dtype=np.float64)


def learnt_links(
    counts: LinkCounts,
    senders: IntArray,
    model: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    params: LearningParams,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The model's ``(R_out, R_in, dR_out/dx, dR_in/dx)`` with the rates replaced by the estimate.

    The gradients are the model's scaled by estimate / model (module docstring).
    """
    r_out, r_in, g_out, g_in = model
    est = estimate(counts, r_out, senders, params)
    scale_out = est / np.maximum(r_out, RATE_FLOOR)
    scale_in = est / np.maximum(r_in, RATE_FLOOR)
    return est, est.copy(), g_out * scale_out[:, None], g_in * scale_in[:, None]
