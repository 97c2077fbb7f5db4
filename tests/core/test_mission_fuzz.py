"""Random mutations of valid missions never produce anything but a clean MissionError."""

from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from commsnav.core.errors import MissionError
from commsnav.core.mission.loader import load_mission
from helpers import DATA, ROOT
from hostile_kit import mutate

BASE = yaml.safe_load((DATA / "good-small.yaml").read_text())
BASE["map"] = str(ROOT / "maps" / "levine-grw.yaml")
JUNK = st.one_of(
    st.none(), st.booleans(), st.integers(-5, 50), st.floats(allow_nan=True), st.text(max_size=8),
    st.lists(st.integers(-3, 40), max_size=3),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)


@st.composite
def mutated(draw):
    return mutate(draw, BASE, JUNK)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutated())
def test_mutated_missions_fail_cleanly(tmp_path_factory, doc):
    path = Path(tmp_path_factory.mktemp("m")) / "mission.yaml"
    path.write_text(yaml.safe_dump(doc))
    try:
        load_mission(path)
    except MissionError as err:
        assert err.file == str(path) or err.file.endswith(".yaml")
        assert err.detail
