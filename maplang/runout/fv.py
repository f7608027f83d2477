"""The ``fv`` scheme's sub-step: HLL finite volumes on the active row spans.

The transport (HLL face flux, slope source, positivity limiter, outlet) and the resistance and
entrainment operators are the kernels of :mod:`maplang.ops.shallow_flow`, which documents the
scheme; this sub-step calls them on the solver's state.
"""

from __future__ import annotations

from ..ops.shallow_flow import basal_resistance, flow_step

__all__ = ["fv_substep"]


def fv_substep(s, dt_limit: float):
    """One CFL sub-step of at most ``dt_limit`` s on solver ``s``, in place.

    :func:`~maplang.ops.shallow_flow.flow_step` (transport) then
    :func:`~maplang.ops.shallow_flow.basal_resistance` (resistance, entrainment, maxima) on
    the solver's state, sharing its :class:`~maplang.ops.shallow_flow.FlowWork`; records the
    cells the step updated in ``s.active_cells``.

    Parameters
    ----------
    s : RunoutSolver
        The solver whose state (``h, mx, my, z, e, k``, maxima, erosion) is advanced.
    dt_limit : float
        Longest admissible step (s), e.g. the time left in the master step.

    Returns
    -------
    dt : float
        The step taken (s); 0 when nothing flows.
    outflow_m3 : float
        Flow volume that left through the outlet (m^3).
    correction_m3 : float
        Volume of round-off negatives set to zero (m^3).
    entrained_bed_m3 : float
        Bed volume eroded (m^3 of bed; ``rho_bed / rho`` times that joins the flow).

    Examples
    --------
    A 2 m release on a 0.5 m/m slope with a 1 m erodible layer; the step keeps the mass
    balance of :mod:`maplang.runout.balance`:

    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> from maplang.ops.shallow_flow import flow_volume
    >>> from maplang.runout import RunoutSolver
    >>> g = Grid.from_origin(0.0, 40.0, 10.0, (4, 4), crs=None)
    >>> dem = Field.from_numpy(np.repeat([[15.0], [10.0], [5.0], [0.0]], 4, axis=1), like=g)
    >>> release = np.zeros((4, 4)); release[1, 1] = 2.0
    >>> s = RunoutSolver(dem, release, erodible=1.0, scheme="fv", delta=10.0, rho_bed=1800.0)
    >>> dt, out, corr, ent = fv_substep(s, 1.0)
    >>> dt > 0, ent > 0
    (True, True)
    >>> round(flow_volume(s.h) - (200.0 + ent * 1800.0 / 2000.0 - out + corr), 9)
    0.0
    """
    s.work.track = s.track
    dt, out, corr = flow_step(s.h, s.mx, s.my, s.z, s.k, dt_limit, s.p, s.dom, s.outlet, s.work)
    if dt == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    s.active_cells = s.work.active_cells()
    ent = basal_resistance(
        s.h,
        s.mx,
        s.my,
        s.z,
        s.e,
        s.erosion,
        s.hmax,
        s.vmax,
        dt,
        s.p,
        s.dom,
        friction=True,
        work=s.work,
    )
    return dt, out, corr, ent
