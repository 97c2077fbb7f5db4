"""The output directory of a run: refuse to mix two runs in one, clear an old one when asked.

``simulate -o DIR`` and a rehearsal (``deploy --dry-run -o DIR``) write a fresh run. A
directory that already holds a run (its plan.json, summary.json, a trial's log, a robot's
log) is refused unless the user passes ``--overwrite``; then the old run's files, and only
those, are removed first. Their logs are never appended to
(:class:`commsnav.runlog.safewrite.RowFile` refuses an existing file); only a real robot's agent
restarted into its own directory continues its log (docs/deploy.md).
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

from commsnav.core.errors import DataError
from commsnav.runlog import safewrite

RUN_FILES = ("plan.json", "summary.json", "run.json", "log.csv", "routes.csv", "radio.csv", "flows.csv",
             "team.csv")
REHEARSAL_FILES = ("mission.key",)  # beside a rehearsal's ROBOT/ directories, with ROBOT.out
TRIAL_DIR = re.compile(r"trial-\d+$")
TEAMMATES = "teammates"


def _is_dir(path: Path) -> bool:
    """A real directory (not a link to one)."""
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except OSError:
        return False


def run_parts(directory: Path) -> list[Path]:
    """The files and trial directories of a run that ``directory`` holds (empty when none)."""
    parts = [directory / name for name in RUN_FILES if os.path.lexists(directory / name)]
    try:
        subdirs = sorted(p for p in directory.iterdir() if _is_dir(p))
    except OSError:
        return parts
    for sub in subdirs:
        try:
            inner = sorted(p for p in sub.iterdir() if _is_dir(p))
        except OSError:
            continue
        if sub.name == TEAMMATES:
            parts += [p for p in inner if any(os.path.lexists(p / n) for n in RUN_FILES)]
        elif any(os.path.lexists(sub / n) for n in RUN_FILES):  # a rehearsal's ROBOT/ directory
            parts.append(sub)
            parts += [directory / f"{sub.name}.out"] if os.path.lexists(directory / f"{sub.name}.out") else []
        else:
            parts += [p for p in inner if TRIAL_DIR.match(p.name)]
    if any(_is_dir(p) and p.parent == directory for p in parts):
        parts += [directory / n for n in REHEARSAL_FILES if os.path.lexists(directory / n)]
    return parts


def check_run_dir(directory: Path, overwrite: bool) -> list[Path]:
    """Raise unless a new run may be written to ``directory``; the old run's parts to clear.

    Called before the long work (planning), so a refused directory costs nothing; nothing is
    removed yet (see :func:`prepare_run_dir`).

    Raises:
        DataError: it is not a directory, lies under something that is not one, or holds a
            run and ``overwrite`` is False.
    """
    directory = Path(directory)
    if os.path.lexists(directory) and not directory.is_dir():
        raise DataError(directory, 0, "exists and is not a directory (give a directory for the run)")
    safewrite.check_target(directory / "run.json")
    parts = run_parts(directory) if directory.is_dir() else []
    if parts and not overwrite:
        shown = ", ".join(str(p.relative_to(directory)) for p in parts[:4])
        more = f" and {len(parts) - 4} more" if len(parts) > 4 else ""
        raise DataError(
            directory, 0,
            f"holds a run already ({shown}{more}): choose another -o, or pass --overwrite to replace it",
        )
    return parts


def prepare_run_dir(directory: Path, overwrite: bool) -> Path:
    """Make ``directory`` ready for a new run: checked, the old run cleared (with overwrite).

    Raises:
        DataError: see :func:`check_run_dir`; or it cannot be created or cleared.
    """
    parts = check_run_dir(directory, overwrite)
    if parts:
        clear_run(Path(directory), parts)
    return safewrite.make_dirs(Path(directory))


def clear_run(directory: Path, parts: list[Path] | None = None) -> None:
    """Remove the files of the run in ``directory`` (nothing else; emptied folders go too).

    Raises:
        DataError: a file cannot be removed.
    """
    for part in run_parts(directory) if parts is None else parts:
        if _is_dir(part):
            _remove_trial(part)
            if part.parent != directory:
                _rmdir_if_empty(part.parent)
        else:
            _remove(part)


def _remove_trial(trial: Path) -> None:
    for name in RUN_FILES:
        if os.path.lexists(trial / name):
            _remove(trial / name)
    if _is_dir(trial / TEAMMATES):  # a deploy's own directory
        for mate in trial.joinpath(TEAMMATES).iterdir():
            if _is_dir(mate):
                _remove_trial(mate)
        _rmdir_if_empty(trial / TEAMMATES)
    _rmdir_if_empty(trial)


def _remove(path: Path) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass
    except OSError as exc:
        raise DataError(path, 0, f"cannot remove the old run's file: {exc.strerror}") from None


def _rmdir_if_empty(path: Path) -> None:
    try:
        os.rmdir(path)
    except OSError:
        pass
