"""Paths shared by the tests (importable thanks to ``pythonpath = tests``)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"


from commsnav.core.mission.variants import (  # noqa: E402, F401  (the tests' shorthand)
    old_world,
    with_centralized,
    with_channel,
    with_section,
    with_world,
)

OLD_RADIO_DBM = -43.0  # the bundled Levine missions' L0 before the shared medium


def old_simulator(mission):
    """A bundled Levine mission as the simulator ran it before issue 10: the old world, the old radio."""
    return old_world(with_channel(mission, l0_dbm=OLD_RADIO_DBM))
