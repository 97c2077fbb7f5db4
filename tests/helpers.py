"""Paths shared by the tests (importable thanks to ``pythonpath = tests``)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"


from commsnav.core.mission.variants import old_world, with_world  # noqa: E402, F401  (the tests' shorthand)
