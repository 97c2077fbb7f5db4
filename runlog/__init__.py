"""Run logs as a library: the format, its writer and readers, and what is computed from them.

``commsnav simulate`` and ``commsnav deploy`` write a run directory (``log.csv``,
``routes.csv``, ``run.json``; docs/run-format.md) with :mod:`.writer`; :mod:`.reader` reads one
back, :mod:`.analysis` and :mod:`.summary` recompute a report's statistics from it, and
:mod:`.trials` runs one simulated trial and logs it (what a worker process does). :mod:`.plans`
and :mod:`.files` read the plan and JSON files commsnav writes.

Import rule: ``commsnav.runlog`` may import ``commsnav.core`` only (never ``cli``, ``deploy``
or ``drivers``); it writes files but prints nothing.
"""
