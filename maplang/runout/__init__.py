"""Runout library: everything the runout model script needs that is not its physics.

* :mod:`~maplang.runout.parameters` -- the one parameter declaration (``RunoutParameters``);
* :mod:`~maplang.runout.inputs` -- input checks, release (raster or polygons), outlet;
* :mod:`~maplang.runout.balance`, :mod:`~maplang.runout.stopping` -- mass-balance log and
  stopping rules;
* :mod:`~maplang.runout.region` -- the active region (wet cells' box plus a margin);
* :mod:`~maplang.runout.solver` -- state, master steps, results and :func:`simulate`;
* :mod:`~maplang.runout.batch_solver` -- S simulations advanced together (a Monte Carlo
  batch), each equal to its :func:`simulate` run;
* :mod:`~maplang.runout.fv` -- the ``fv`` scheme's sub-step.
* :mod:`~maplang.runout.summary` -- Monte Carlo summaries (Table 4.3 normal fits, flow-path
  medians).

The ``massmov2d`` scheme is the map-algebra script ``models/runout.py``.
"""

from .inputs import RunoutInputError, check_dem, prepare_inputs, read_release
from .parameters import SOLVER_KEYS, RunoutParameters, solver_params
from .region import Window, wet_box
from .solver import RunoutResult, RunoutSolver, simulate

__all__ = [
    "SOLVER_KEYS",
    "RunoutInputError",
    "RunoutParameters",
    "RunoutResult",
    "RunoutSolver",
    "Window",
    "check_dem",
    "prepare_inputs",
    "read_release",
    "simulate",
    "solver_params",
    "wet_box",
]
