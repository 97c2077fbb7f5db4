"""Every source folder ships: the explicit package list in pyproject.toml stays complete."""

import tomllib

from helpers import ROOT


def test_every_package_folder_is_listed():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    found = set()
    for name, folder in config["package-dir"].items():
        assert name == f"commsnav.{folder}", name
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            found.add(".".join([name, *rel.parts]) if rel.parts else name)
    code_folders = {p.parent.name for p in ROOT.glob("*/__init__.py")}
    assert code_folders <= set(config["package-dir"].values()), "a top-level package folder is not mapped"
    assert found <= listed, f"add to [tool.setuptools] packages: {sorted(found - listed)}"


def test_bundled_data_ships():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    data = config["package-data"]
    assert "*.yaml" in data["commsnav.missions"] and "*.pgm" in data["commsnav.maps"]
    assert "sweeps/*.yaml" in data["commsnav.missions"]  # bundled sweeps (missions/sweeps/)
    assert list((ROOT / "missions" / "sweeps").glob("*.yaml"))
    assert "__init__.py" not in {p.name for p in ROOT.glob("*.py")}
