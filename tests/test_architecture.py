"""The house rules that the folders promise, checked on the source (docs/architecture.md)."""

from __future__ import annotations

import ast
import inspect
import re
import subprocess
import sys

from pydantic import BaseModel

from commsnav.core.mission import spec as mission_spec
from commsnav.core.mission import world_spec
from helpers import ROOT

# which commsnav packages each layer may import (docs/architecture.md, "Import rules")
ALLOWED = {
    "core": {"core"},
    "drivers": {"core", "drivers"},
    "runlog": {"core", "runlog"},
    "deploy": {"core", "drivers", "runlog", "deploy"},
    "cli": {"core", "drivers", "runlog", "deploy", "cli"},
}

# mission fields that core may leave unread, with the reason
UNREAD = {
    "MissionSpec.description": "free text for people; shown by commsnav validate",
}


def imported_layers(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        for name in names:
            parts = name.split(".")
            if parts[0] == "commsnav" and len(parts) > 1:
                yield parts[1], node.lineno


def test_each_layer_imports_only_the_layers_below_it():
    broken = []
    for layer, allowed in ALLOWED.items():
        for path in (ROOT / layer).rglob("*.py"):
            for used, line in imported_layers(path):
                if used not in allowed | {"missions", "maps"}:
                    broken.append(f"{path.relative_to(ROOT)}:{line} imports commsnav.{used}")
    assert not broken, "\n".join(broken)


def test_core_prints_nothing_and_reads_files_only_in_the_loader():
    offenders = []
    for path in (ROOT / "core").rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        rel = path.relative_to(ROOT).as_posix()
        if re.search(r"^\s*print\(", text, re.M):
            offenders.append(f"{rel}: print")
        file_io = re.search(r"\bopen\(|\.read_text\(|\.read_bytes\(|\.write_", text)
        if rel not in ("core/mission/loader.py", "core/safeio.py") and file_io:
            offenders.append(f"{rel}: file I/O")
        writes = re.search(
            r"os\.(write|replace|rename|unlink|mkdir|makedirs|ftruncate)\(|O_WRONLY|O_RDWR|mkstemp", text
        )
        if writes:  # core/safeio.py reads; writing is runlog/safewrite.py
            offenders.append(f"{rel}: writes files")
    assert not offenders, offenders


def test_the_robot_controller_loads_no_solver_no_planner_no_simulator():
    code = (
        "import sys, commsnav.core.control.controller, commsnav.core.control.configs\n"
        "bad = [m for m in ('clarabel', 'cvxpy', 'ompl', 'commsnav.core.sim', 'commsnav.core.planner')"
        " if m in sys.modules]\n"
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"the controller imports {out.stdout.strip()}"


def test_every_mission_field_is_read_by_core():
    """A field that is validated and published in the schema but read by nothing is a lie."""
    models = [c for module in (mission_spec, world_spec)
              for _, c in inspect.getmembers(module, inspect.isclass)
              if issubclass(c, BaseModel) and c.__module__ == module.__name__]
    skip = {ROOT / "core" / "mission" / name
            for name in ("spec.py", "world_spec.py", "checks.py", "schema_errors.py")}
    sources = [p.read_text(encoding="utf-8") for p in (ROOT / "core").rglob("*.py") if p not in skip]
    unread = []
    for model in models:
        for name in model.model_fields:
            if not any(re.search(r"\." + name + r"\b", s) for s in sources):
                unread.append(f"{model.__name__}.{name}")
    assert set(unread) <= set(UNREAD), f"read nowhere in core: {sorted(set(unread) - set(UNREAD))}"
    assert set(UNREAD) <= set(unread), f"now read, drop from UNREAD: {sorted(set(UNREAD) - set(unread))}"
