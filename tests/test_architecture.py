"""The house rules that the folders promise, checked on the source (docs/architecture.md)."""

from __future__ import annotations

import ast
import inspect
import os
import re
import signal
import subprocess
import sys

from pydantic import BaseModel

from commsnav.core.mission import spec as mission_spec
from commsnav.core.mission import world_spec
from helpers import ROOT, imported_modules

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


# what a robot's onboard process (commsnav deploy MISSION --robot ID) may not load: the
# planner's search, the routing solver, the simulator, plotting and cluster libraries
ROBOT_FORBIDDEN = ("ompl", "clarabel", "cvxpy", "matplotlib", "dask", "distributed", "scipy.stats",
                   "commsnav.core.routing.solver", "commsnav.core.planner", "commsnav.core.sim",
                   "commsnav.cli.commands_plan", "commsnav.cli.commands_simulate")
# ... except what it reads or shares: a plan file (the Plan model and its check against the
# mission), and the packet-slot arithmetic its flow traffic shares with the simulated medium
ROBOT_ALLOWED = {"commsnav.core.planner", "commsnav.core.planner.plan", "commsnav.core.planner.plan_check",
                 "commsnav.core.planner.budget", "commsnav.core.sim", "commsnav.core.sim.network",
                 "commsnav.core.sim.ledger"}  # network's slot arithmetic and its flows' ledger (pure)


def test_the_robot_process_loads_no_planner_no_solver_no_simulator(tmp_path):
    """A mobile robot's real process on emulated devices, traced until it waits for the base."""
    from commsnav.drivers.keyfile import new_key
    from commsnav.drivers.testbed import Air, EmulatedRoboClaw, EmulatedXBee

    key = tmp_path / "mission.key"
    new_key(key)
    xbee = EmulatedXBee(Air(), 0x0013A20041000005, "sensing").start()
    motors = EmulatedRoboClaw().start()
    code = "from commsnav.cli.app import main; main()"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    trace = (tmp_path / "stderr").open("w+")  # a file, not a pipe: nobody drains it while we wait
    proc = subprocess.Popen(
        [sys.executable, "-X", "importtime", "-c", code, "deploy", "levine-corner", "--robot", "sensing",
         "--radio", xbee.port, "--motors", motors.port, "--key", str(key), "-o", str(tmp_path / "run")],
        stdout=subprocess.PIPE, stderr=trace, text=True, cwd=ROOT, env=env,
    )
    try:
        seen = []
        for line in proc.stdout:  # ends at the process's exit if it never waits
            seen.append(line)
            if "waiting for the base" in line:
                break
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        xbee.stop()
        motors.stop()
    trace.seek(0)
    err = trace.read()
    trace.close()
    assert any("waiting for the base" in line for line in seen), "".join(seen) + out + err[-3000:]
    modules = imported_modules(err)
    assert "commsnav.deploy.agent" in modules and "commsnav.core.control.controller" in modules
    loaded = sorted(m for m in modules - ROBOT_ALLOWED for bad in ROBOT_FORBIDDEN
                    if m == bad or m.startswith(bad + "."))
    assert loaded == [], f"the robot process imports {loaded}"
