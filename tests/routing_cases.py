"""Random routing problems for property tests: a spec and a formation (robots >= 0.5 m apart)."""

from __future__ import annotations

import numpy as np
from hypothesis import assume
from hypothesis import strategies as st

from commsnav.core.routing import Flow, RoutingSpec


@st.composite
def formations(draw: st.DrawFn, width: float = 30.0, depth: float = 10.0
               ) -> tuple[RoutingSpec, np.ndarray]:
    """3-6 robots in a width x depth box, 1-2 flows, any confidence and both options."""
    n = draw(st.integers(3, 6))
    flows = []
    for _ in range(draw(st.integers(1, 2))):
        src = draw(st.integers(0, n - 1))
        dst = draw(st.integers(0, n - 2))
        dst = dst + 1 if dst >= src else dst
        flows.append(Flow(src, dst, draw(st.floats(0.05, 0.6))))
    spec = RoutingSpec(n, tuple(flows), draw(st.floats(0.6, 0.95)), draw(st.booleans()), draw(st.booleans()))
    coord = st.tuples(st.floats(0, width), st.floats(0, depth))
    pos = np.array(draw(st.lists(coord, min_size=n, max_size=n)))
    gaps = np.linalg.norm(pos[:, None] - pos[None], axis=-1)[np.triu_indices(n, 1)]
    assume(gaps.min() >= 0.5)  # robots are discs: a formation never puts two at one point
    return spec, pos
