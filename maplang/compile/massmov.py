"""A MassMov2D-like debris-flow step written in maplang map algebra (the ``@fused`` yardstick).

The same scheme as the hand-fused Numba kernel ``scripts/bench_fused.py`` compares it with: explicit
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

__all__ = ["massmov_step"]


def massmov_step(h, hu, hv, z, dt, dx, g, k, tand, xi, hmin):
    """One explicit step of the scheme in the module docstring.

    Parameters
    ----------
    h : Field
        Flow depth (m).
    hu, hv : Field
        Momenta per unit density along columns (+1) and rows (+1) (m^2/s).
    z : Field
        Bed elevation (m).
    dt : float
        Time step (s).
    dx : float
        Cell size (m).
    g : float
        Gravitational acceleration (m/s^2).
    k : float
        Earth-pressure coefficient.
    tand : float
        ``tan(delta)``, the Voellmy friction coefficient.
    xi : float
        Voellmy turbulence coefficient (m/s^2).
    hmin : float
        Wet threshold (m): thinner cells have no velocity.

    Returns
    -------
    h, hu, hv : Field
        The new depth and momenta; missing values on the outer ring (``shift`` reads off
        the map there).

    Examples
    --------
    A two-cell pile starts to spread (the deeper cell west, the other east), keeping its
    mass:

    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> g = Grid.from_origin(0.0, 70.0, 10.0, (7, 7))
    >>> h0 = np.zeros((7, 7)); h0[3, 3], h0[3, 4] = 2.0, 1.0
    >>> h, zero = Field.from_numpy(h0, like=g), Field.full(0.0, g)
    >>> h1, hu1, hv1 = massmov_step(h, zero, zero, zero, 0.1, 10.0, 9.81, 1.0, 0.01, 500.0, 1e-3)
    >>> h1n, hun = h1.values, hu1.values
    >>> round(float(np.nansum(h1n)), 12), bool(hun[3, 3] < 0 < hun[3, 4])
    (3.0, True)
    """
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
