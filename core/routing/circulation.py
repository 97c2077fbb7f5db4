"""Cancelling circulations in a routing: the same margins, no more variance, routes a person draws.

The robust SOCP (paper section 3.1, eq. 4-6) leaves the relays' constraints with room to spare,
and an interior-point solver returns a point inside the optimal face rather than a vertex: a
relay's spare airtime is spread over links that send data round in circles, for example
r1 -> r2 and r2 -> r1 in the same flow. :func:`cancel_circulations` removes every such cycle
from every flow and returns a routing that is acyclic per flow and at least as good in every
constraint of the SOCP. :class:`~commsnav.core.routing.solver.RoutingSolver` applies it to
each solution, so plans, the centralized system and the reports all see the clean routing.

**What is cancelled.** The data rate of flow k on link i -> j is f_ij = alpha_ij^k R_ij
(R = the expected rates, ``mean``). A cycle is a directed cycle of links with f_ij > 0; it is
cancelled by lowering f by its smallest value delta along it, i.e.
alpha_ij^k -= delta / R_ij on each of its links (the cancellation is in rate units, not in
airtime: subtracting the same airtime from links of different rates would change the margins).
The link that carried delta drops to alpha = 0 exactly. Links with R_ij = 0 carry no data at
all; their airtime is set to 0 as well. Links with R_ij < 0 (never produced by a channel, but
not rejected by the solver) are left untouched and are not part of the cycle graph.

**Proof that nothing gets worse** (exact arithmetic; the formulas are those of
:mod:`.solver` and :func:`.checks.margins`):

1. *Mean margins are unchanged.* Eq. 1, a_i^k = sum_j alpha_ij^k R_ij - sum_j alpha_ji^k R_ji,
   is node i's outflow of flow k minus its inflow, in rate units. Every node of a cancelled
   cycle loses delta on exactly one outgoing link and delta on exactly one incoming link of
   the cycle (a cycle visits a node once), so its a_i^k is unchanged; nodes off the cycle
   and the other flows are not touched. Dropping a link with R_ij = 0 changes a_i^k and
   a_j^k by alpha_ij^k * 0 = 0. This holds for every node, sources, relays and destinations.
2. *Variances do not grow.* The variance of margin (i, k) is
   sum_j (alpha_ij^k)^2 V_ij + sum_j (alpha_ji^k)^2 V_ji with V >= 0 (the solver rejects
   V < -1e-12 and uses max(V, 0) in its cone). Each alpha only decreases and stays >= 0
   (delta <= f_ij, so alpha_ij^k - delta / R_ij >= 0), so each alpha^2 does not grow and no
   term with a non-negative coefficient grows. Every standard deviation is non-increasing.
   (This is where V >= 0 is needed: :func:`.checks.margins` reports the variance with V as
   given, so a V the solver tolerates in [-1e-12, 0) could raise a reported variance by at
   most 1e-12 alpha^2; the cone the SOCP enforces uses max(V, 0) and cannot.)
3. *Every constraint still holds, with the same s.* Eq. 5 reads
   a_i^k - m_i^k >= z sd_i^k with z = Phi^-1(confidence) > 0 (the spec enforces
   confidence > 1/2) and m_i^k = a_min^k + s at the source, 0 at the relays (s there too
   with ``RoutingSpec.slack_everywhere``); m does not depend on alpha, so the left side is
   unchanged (1.) and the right side does not grow (2.), so it still holds, and every robust
   margin a - z sd is at least what it was. Eq. 2 (and the receive share) are sums of alpha,
   which do not grow. alpha >= 0 holds by 2. No link is ever raised, so no link the solver
   fixes to zero (out of a destination, self loops, into a source unless
   ``slack_everywhere``) becomes positive; a cycle through a source is cancelled like any
   other, since 1. holds at every node. The slack s is not a routing variable and is kept,
   so an optimal solution stays optimal.
4. *It terminates acyclic.* Each cancellation sets at least one link to zero and no link
   rises, so there are at most (number of links) cancellations per flow; the search stops
   only when a depth-first search finds no cycle among the links with alpha > 0, R > 0.

In floating point, the unchanged margins of 1. change by rounding only (a few ulp of the
flows, ~1e-16, far below ``FEAS_TOL`` = 1e-7); 2. and the acyclicity hold exactly, since each
alpha is lowered by a non-negative amount, clipped at 0, and a link that reaches f = 0 is set
to alpha = 0.

**Algorithm.** One depth-first search per flow that cancels a cycle as soon as it meets a
link back into its stack, then backs up to the tail of the first link it zeroed (the nodes
above are re-opened; nodes already finished stay finished, since cancelling only removes
links). An interior-point optimum has a cycle in nearly every flow (most of them of
airtimes ~1e-8, but 63-100% of the raw solutions of 5-20 random robots have one among the
routes above 0.01 that ``commsnav validate`` shows), and about one cancellation per two
links. ``bench/routing.py --only 5`` measures the cost: median 8 / 25 / 75 / 200 / 800 us
for N = 3 / 5 / 8 / 12 / 20 robots and one flow, 8-14% of a solve up to N = 8 and 4-8%
beyond (2026-12-15, the 2-core machine shared with other jobs); the planner's feasible()
checks on corridor segments cost 0.94x-1.03x (three runs: within the noise), since an
acyclic optimum can be re-used as a warm plan more often (13% -> 18% of the checks).
"""

from __future__ import annotations

import numpy as np

from commsnav.core.arrays import FloatArray


def cancel_circulations(alpha: FloatArray, mean: FloatArray) -> FloatArray:
    """The routing with every directed cycle of every flow cancelled (see the module proof).

    Args:
        alpha: (N, N, K) routing, alpha_ij^k >= 0 (not modified).
        mean: (N, N) expected link rates R_ij.

    Returns:
        A new (N, N, K) routing, acyclic per flow on the links with alpha > 0 and R > 0, with
        the same mean margins (eq. 1), no larger standard deviations and no larger airtime
        shares.
    """
    out = np.array(alpha, dtype=np.float64, copy=True)
    rate: list[list[float]] = np.asarray(mean, dtype=np.float64).tolist()
    n = out.shape[0]
    for k in range(out.shape[2]):
        air: list[list[float]] = out[:, :, k].tolist()
        f = [[0.0] * n for _ in range(n)]  # rate of the flow per link, alpha R
        adj: list[list[int]] = [[] for _ in range(n)]
        changed = False
        for i in range(n):
            ai, ri, fi, adj_i = air[i], rate[i], f[i], adj[i]
            for j in range(n):
                if ai[j] > 0.0 and j != i:
                    if ri[j] > 0.0:
                        adj_i.append(j)
                        fi[j] = ai[j] * ri[j]
                    elif ri[j] == 0.0:  # a link with no expected rate carries nothing
                        ai[j] = 0.0
                        changed = True
        if _cancel_flow(f, air, adj, rate) or changed:
            out[:, :, k] = air
    return out


def _cancel_flow(f: list[list[float]], air: list[list[float]], adj: list[list[int]],
                 rate: list[list[float]]) -> int:
    """Cancel every cycle of one flow in place (f: rate per link, air: its airtime alpha).

    Args:
        f: (N, N) rate of the flow per link (alpha R).
        air: (N, N) airtime alpha of the flow per link.
        adj: per node, the heads of its links with alpha > 0 and R > 0.
        rate: (N, N) expected rates R.

    Returns:
        The number of cycles cancelled.
    """
    n = len(f)
    state = [0] * n  # 0 open, 1 on the stack, 2 finished (nothing cyclic reachable)
    ptr = [0] * n  # next entry of adj[i] to look at
    cancelled = 0
    for root in range(n):
        if state[root] or not adj[root]:
            continue
        stack = [root]
        state[root] = 1
        while stack:
            i = stack[-1]
            row, p = adj[i], ptr[i]
            while p < len(row) and (air[i][row[p]] <= 0.0 or state[row[p]] == 2):
                p += 1
            ptr[i] = p
            if p == len(row):
                state[i] = 2
                stack.pop()
                continue
            j = row[p]
            if state[j] == 0:
                state[j] = 1
                stack.append(j)
                continue
            cycle = stack[stack.index(j):]  # j -> ... -> i, closed by the link i -> j
            first = _cancel_cycle(f, air, rate, cycle)
            for node in cycle[first + 1:]:
                state[node] = 0
            del stack[len(stack) - len(cycle) + first + 1:]
            cancelled += 1
    return cancelled


def _cancel_cycle(f: list[list[float]], air: list[list[float]], rate: list[list[float]],
                  cycle: list[int]) -> int:
    """Lower the flow along ``cycle`` by its minimum; the position of the first zeroed link."""
    links = list(zip(cycle, cycle[1:] + cycle[:1], strict=True))
    delta = min(f[a][b] for a, b in links)
    first = -1
    for t, (a, b) in enumerate(links):
        rest = f[a][b] - delta
        left = max(air[a][b] - delta / rate[a][b], 0.0) if rest > 0.0 else 0.0
        f[a][b], air[a][b] = (rest, left) if left > 0.0 else (0.0, 0.0)
        if left <= 0.0 and first < 0:
            first = t
    return first
