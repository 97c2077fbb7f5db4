"""Every command has --help and is documented in the README (sqlite-utils' rule)."""

import pytest

from commsnav.cli.app import COMMANDS as LISTED
from helpers import ROOT

COMMANDS = sorted(LISTED)


def test_expected_commands_exist():
    assert {"validate", "show", "schema"} <= set(COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_command_has_help(run_cli, command):
    result = run_cli(command, "--help")
    assert result.code == 0
    assert "Usage: commsnav " + command in result.out


@pytest.mark.parametrize("command", COMMANDS)
def test_command_is_documented_in_readme(command):
    readme = (ROOT / "README.md").read_text()
    assert f"commsnav {command}" in readme
