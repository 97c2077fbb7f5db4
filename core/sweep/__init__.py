"""Parameter sweeps: the sweep file's schema, its design points, and loading a point's mission.

* :mod:`.spec`: the pydantic model of a sweep file (the file format).
* :mod:`.design`: the points of a grid or of a seeded random design.
* :mod:`.loader`: reading a sweep file (through the mission loader) and loading the mission of
  each point with its parameters as overrides.

Running the tasks and writing the results is :mod:`commsnav.runlog.sweep`'s job.
"""

from commsnav.core.sweep.design import SweepPoint, sweep_points
from commsnav.core.sweep.loader import Sweep, load_point, load_sweep
from commsnav.core.sweep.spec import ParameterRange, SweepSpec

__all__ = ["ParameterRange", "Sweep", "SweepPoint", "SweepSpec", "load_point", "load_sweep", "sweep_points"]
