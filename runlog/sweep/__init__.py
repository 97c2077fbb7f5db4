"""Running a sweep and keeping its results: tasks, engines, the directory and the table.

* :mod:`.tasks`: what a worker runs (a point's plan, a trial), data in and out.
* :mod:`.engine`: local processes or a Dask cluster, bounded in flight, retry once.
* :mod:`.store`: the sweep's directory (simulate's run layout per point, sweep.json, resume).
* :mod:`.table`: one row per trial, CSV and Parquet.
* :mod:`.run`: the client's loop that ties them together.
"""
