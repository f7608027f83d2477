"""A MassMov2D-like debris-flow step written in maplang map algebra (the ``@fused`` yardstick).

The same scheme as ``shared/perf/massmov_reference.py`` (hand-fused Numba kernel): explicit
depth-averaged update of flow depth ``h`` [m] and momenta ``hu``, ``hv`` [m2/s] over bed
elevation ``z`` [m], with

* velocities ``u = hu / h`` where ``h > hmin``, else 0;
* donor-cell (upwind) fluxes on the four faces, face velocity the mean of the two cells, e.g.
  east face ``a = (u + u_E) / 2``, ``F = a * (h if a >= 0 else h_E)``; the west face flux is
  the east flux of the western neighbour (``shift``), likewise north/south;
* gravity plus earth pressure ``S_x = -g h d(z + k h)/dx`` (central difference);
* Voellmy friction ``s_f = tan(delta) + |u|**2 / (xi h)``, applied as an impulse
  ``dt g h s_f`` that stops the cell when it exceeds the momentum.

Here "north" means row + 1, as in the reference. Run it with
``region=(1, nrows - 1, 1, ncols - 1)`` and outputs whose outer ring is 0 to reproduce the
reference's boundary ring held at 0.
"""

from __future__ import annotations

from ..ops.focal import shift
from ..ops.local import ifthenelse, sqrt


def massmov_step(h, hu, hv, z, dt, dx, g, k, tand, xi, hmin):
    """One step; returns (h, hu, hv) new. dt [s], dx [m], g [m/s2], k earth-pressure
    coefficient [-], tand = tan(delta) [-], xi Voellmy turbulence coefficient [m/s2], hmin
    wet threshold [m]."""
    c = dt / dx
    hid = 0.5 / dx
    wet = h > hmin
    u = ifthenelse(wet, hu / h, 0.0)
    v = ifthenelse(wet, hv / h, 0.0)
    # east faces (column + 1); the west face of a cell is the east face of its neighbour
    a = 0.5 * (u + shift(u, 0, 1))
    east = a >= 0.0
    fh = a * ifthenelse(east, h, shift(h, 0, 1))
    fu = a * ifthenelse(east, hu, shift(hu, 0, 1))
    fv = a * ifthenelse(east, hv, shift(hv, 0, 1))
    # "north" faces (row + 1)
    b = 0.5 * (v + shift(v, 1, 0))
    north = b >= 0.0
    gh = b * ifthenelse(north, h, shift(h, 1, 0))
    gu = b * ifthenelse(north, hu, shift(hu, 1, 0))
    gv = b * ifthenelse(north, hv, shift(hv, 1, 0))
    hnew = h - c * (fh - shift(fh, 0, -1) + gh - shift(gh, -1, 0))
    eta = z + k * h
    sx = -g * h * (shift(eta, 0, 1) - shift(eta, 0, -1)) * hid
    sy = -g * h * (shift(eta, 1, 0) - shift(eta, -1, 0)) * hid
    hus = hu - c * (fu - shift(fu, 0, -1) + gu - shift(gu, -1, 0)) + dt * sx
    hvs = hv - c * (fv - shift(fv, 0, -1) + gv - shift(gv, -1, 0)) + dt * sy
    sf = ifthenelse(wet, tand + (u * u + v * v) / (xi * h), 0.0)
    m = sqrt(hus * hus + hvs * hvs)
    fr = dt * g * h * sf
    fac = ifthenelse((hnew <= hmin) | (m <= fr), 0.0, 1.0 - fr / m)
    return hnew, hus * fac, hvs * fac
