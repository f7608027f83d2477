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

    Returns ``(dt, outflow_m3, correction_m3, entrained_bed_m3)``; ``dt = 0`` when nothing
    flows."""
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
