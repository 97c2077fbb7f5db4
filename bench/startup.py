"""Start-up benchmark: how long a person waits for ``commsnav``, beside ``python -c pass``.

    .venv/bin/python bench/startup.py [--repeats 5]

Rows, each the median wall time of ``--repeats`` fresh processes, measured in the same run
and interleaved so that a loaded machine slows all of them alike:

* ``python -c pass``: the interpreter alone (the floor);
* ``commsnav --help``;
* ``commsnav validate levine-corner`` (load the mission, its map and channel, solve the start
  formation's routing, print the tables);
* ``commsnav deploy levine-corner --robot sensing``: a robot's onboard process on emulated
  hardware (an XBee and a RoboClaw on pseudo-terminals, served from this process) from its
  start until it prints that it waits for the base, i.e. the parsing, the imports, the mission
  and both devices opened.

Targets: ``--help`` <= 0.3 s, ``validate`` <= 1.5 s, ``deploy --robot`` <= 1 s. The wall
clock is what a person waits for (the target applies to it); the process's CPU time (user +
system) is printed beside it, which a loaded machine disturbs less, and the ratio to
``python -c pass``.
"""

from __future__ import annotations

import argparse
import os
import resource
import selectors
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

COMMSNAV = [sys.executable, "-c", "from commsnav.cli.app import main; main()"]
WAITING = "waiting for the base"
TARGETS = {"--help": 0.3, "validate levine-corner": 1.5, "deploy --robot (until it waits)": 1.0}


def timed_run(args: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds (user + system) of a process run to its end (output discarded)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def cpu_of(pid: int) -> float:
    """CPU seconds (user + system) a running process has used so far (Linux /proc; nan elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def robot_until_waiting(args: list[str], timeout: float = 60.0) -> tuple[float, float, str, str]:
    """Start a robot process; the wall and CPU seconds until it says it waits for the base.

    The process is interrupted (Ctrl-C: it stops its motors) once it says so; its stdout
    and stderr are returned too (wall and CPU are nan if it never said so).
    """
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "COLUMNS": "200"}
    errors = tempfile.TemporaryFile("w+")  # not a pipe: nobody drains it while we read stdout
    t0 = time.perf_counter()
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=errors, text=True, env=env)
    assert proc.stdout is not None
    waited = cpu = float("nan")
    seen = ""
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = t0 + timeout
    try:
        while time.perf_counter() < deadline:
            if not sel.select(timeout=max(0.0, deadline - time.perf_counter())):
                break
            line = proc.stdout.readline()
            if not line:
                break
            seen += line
            if WAITING in line:
                waited = time.perf_counter() - t0
                cpu = cpu_of(proc.pid)
                break
    finally:
        sel.close()
        proc.send_signal(signal.SIGINT)  # the robot's Ctrl-C: it stops its motors
        out, _ = proc.communicate(timeout=30)
        errors.seek(0)
        err = errors.read()
        errors.close()
    return waited, cpu, seen + out, err


class EmulatedRobot:
    """One mobile robot's XBee and RoboClaw on pseudo-terminals, served from this process."""

    def __init__(self, name: str) -> None:
        from commsnav.drivers.testbed import Air, EmulatedRoboClaw, EmulatedXBee

        self.xbee = EmulatedXBee(Air(), 0x0013A20041000001, name).start()
        self.motors = EmulatedRoboClaw().start()

    def args(self, mission: str, robot: str, key: Path, out: Path) -> list[str]:
        """The robot's ``commsnav deploy`` command line on these devices."""
        return [*COMMSNAV, "deploy", mission, "--robot", robot, "--radio", self.xbee.port,
                "--motors", self.motors.port, "--key", str(key), "-o", str(out), "--duration", "60"]

    def close(self) -> None:
        """Stop both devices."""
        self.xbee.stop()
        self.motors.stop()


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    from commsnav.drivers.keyfile import new_key

    with tempfile.TemporaryDirectory() as tmp:
        key = Path(tmp) / "mission.key"
        new_key(key)
        robot = EmulatedRobot("sensing")
        runs = iter(range(10**6))

        def deploy_start() -> tuple[float, float]:
            waited, cpu, out, err = robot_until_waiting(
                robot.args("levine-corner", "sensing", key, Path(tmp) / f"run{next(runs)}")
            )
            if waited != waited:  # nan: it never said so
                raise SystemExit(f"the robot never waited for the base:\n{out}\n{err}")
            return waited, cpu

        rows: dict[str, Callable[[], tuple[float, float]]] = {
            "python -c pass": lambda: timed_run([sys.executable, "-c", "pass"]),
            "--help": lambda: timed_run([*COMMSNAV, "--help"]),
            "validate levine-corner": lambda: timed_run([*COMMSNAV, "validate", "levine-corner"]),
            "deploy --robot (until it waits)": deploy_start,
        }
        times: dict[str, list[tuple[float, float]]] = {name: [] for name in rows}
        try:
            for _ in range(args.repeats):
                for name, run in rows.items():
                    times[name].append(run())
        finally:
            robot.close()
    load = os.getloadavg()
    print(f"## start-up, wall clock, median of {args.repeats} fresh processes "
          f"(load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, {os.cpu_count()} cores)")
    floor = statistics.median(w for w, _ in times["python -c pass"])
    print(f"{'command':<34} {'wall s':>7} {'min s':>6} {'cpu s':>6} {'x python':>9} {'target s':>9}")
    for name, xs in times.items():
        med = statistics.median(w for w, _ in xs)
        cpu = statistics.median(c for _, c in xs)
        target = TARGETS.get(name)
        verdict = "" if target is None else f"{target:>9.1f} {'OK' if med <= target else 'MISSED'}"
        fastest = min(w for w, _ in xs)
        print(f"{name:<34} {med:>7.3f} {fastest:>6.3f} {cpu:>6.3f} {med / floor:>9.1f} {verdict}")


if __name__ == "__main__":
    main()
