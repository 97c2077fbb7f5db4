"""The sweep engine: workers that die, retries alone, and tasks that add tasks."""

import pytest
from sweep_tasks import square_or_die

from commsnav.runlog.sweep.engine import EngineError, LocalEngine, parse_local, run_tasks


def run(engine, tasks, more=None):
    results, failures = {}, {}

    def on_result(task, result):
        results[task[0]] = result
        return more(task, result) if more else []

    run_tasks(engine, square_or_die, tasks, on_result, lambda task, why: failures.setdefault(task[0], why))
    return results, failures


def test_a_task_that_kills_its_worker_is_retried_once_then_failed_and_the_rest_go_on(tmp_path):
    engine = LocalEngine(2)
    try:
        tasks = [(n, None, None) for n in range(8)]
        tasks[3] = (3, "always", None)
        tasks[5] = (5, "once", str(tmp_path / "five"))
        results, failures = run(engine, tasks)
    finally:
        engine.close(cancel=False)
    assert set(failures) == {3} and "worker died twice" in failures[3]
    assert results == {n: n * n for n in range(8) if n != 3}  # 5 died once and came back
    assert (tmp_path / "five").exists()


def test_results_may_add_tasks_which_run_too():
    engine = LocalEngine(1)
    try:
        results, failures = run(engine, [(2, None, None)],
                                more=lambda task, result: [(result, None, None)] if result < 100 else [])
    finally:
        engine.close(cancel=False)
    assert results == {2: 4, 4: 16, 16: 256} and not failures


@pytest.mark.parametrize("text", ["local", "local:0", "remote:2", "local:x"])
def test_a_bad_local_cluster_is_refused(text):
    with pytest.raises(EngineError, match="expected local:N"):
        parse_local(text)


def test_on_a_local_dask_cluster_a_dying_task_is_retried_once_too(tmp_path):
    from commsnav.runlog.sweep.engine import DaskEngine

    engine = DaskEngine(cluster="local:2")
    try:
        addresses = engine.addresses()
        tasks = [(n, None, None) for n in range(6)]
        tasks[1] = (1, "always", None)
        tasks[4] = (4, "once", str(tmp_path / "four"))
        results, failures = run(engine, tasks)
    finally:
        engine.close(cancel=False)
    assert addresses and all(a.startswith("tcp://127.0.0.1:") for a in addresses)  # loopback only
    assert set(failures) == {1} and "KilledWorker" in failures[1]
    assert results == {n: n * n for n in range(6) if n != 1}
