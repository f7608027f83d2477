"""Mass-balance log of a runout run (volumes in m^3 of flow, i.e. mass / rho).

``initial + entrained * rho_bed / rho - outflow + correction = current``: ``entrained`` is the
bed volume eroded (m^3 of bed), ``outflow`` the volume that left through open boundary faces and
``correction`` the volume of round-off negatives set to zero (logged, never a rescale). One
record per master step, with the relative error of the balance.
"""

from __future__ import annotations

__all__ = ["MassBalance"]


class MassBalance:
    """Running totals of a run's volume sources and sinks.

    Parameters
    ----------
    initial : float
        Flow volume on the grid at the start (m^3).
    rho, rho_bed : float
        Flow and erodible-bed densities (kg/m^3); entrained bed volume counts as
        ``rho_bed / rho`` times its volume of flow.

    Examples
    --------
    >>> b = MassBalance(100.0, rho=2000.0, rho_bed=1800.0)
    >>> b.add(entrained=10.0, outflow=5.0)
    >>> rec = b.record(t=1.0, substeps=3, current=104.0)
    >>> rec["entrained_flow"], rec["rel_error"]
    (9.0, 0.0)
    """

    def __init__(self, initial: float, rho: float, rho_bed: float):
        self.initial, self.rho, self.rho_bed = float(initial), float(rho), float(rho_bed)
        self.entrained = self.outflow = self.correction = 0.0

    def add(self, entrained=0.0, outflow=0.0, correction=0.0) -> None:
        """Add one sub-step's entrained bed volume, outflow and correction (m^3).

        Parameters
        ----------
        entrained : float
            Bed volume eroded (m^3 of bed).
        outflow : float
            Volume that left through open boundary faces (m^3).
        correction : float
            Volume of round-off negatives set to zero (m^3).

        Returns
        -------
        None

        Examples
        --------
        >>> b = MassBalance(1.0, 2000.0, 2000.0)
        >>> b.add(outflow=0.25)
        >>> b.outflow
        0.25
        """
        self.entrained += entrained
        self.outflow += outflow
        self.correction += correction

    def record(self, t: float, substeps: int, current: float) -> dict:
        """The balance at time ``t`` (s) with ``current`` m^3 of flow on the grid.

        Parameters
        ----------
        t : float
            Simulated time (s).
        substeps : int
            Number of sub-steps taken so far.
        current : float
            Flow volume now on the grid (m^3).

        Returns
        -------
        dict
            ``t``, ``substeps``, ``volume_initial``, ``entrained_bed``, ``entrained_flow``,
            ``outflow``, ``correction``, ``volume_current``, ``rel_error`` (``(current -
            expected) / expected``) and ``mass_kg``.

        Examples
        --------
        >>> b = MassBalance(100.0, 2000.0, 2000.0)
        >>> rec = b.record(0.0, 0, 99.0)
        >>> rec["rel_error"], rec["mass_kg"]
        (-0.01, 198000.0)
        """
        ent_flow = self.entrained * self.rho_bed / self.rho
        expected = self.initial + ent_flow - self.outflow + self.correction
        return dict(
            t=t,
            substeps=substeps,
            volume_initial=self.initial,
            entrained_bed=self.entrained,
            entrained_flow=ent_flow,
            outflow=self.outflow,
            correction=self.correction,
            volume_current=current,
            rel_error=(current - expected) / max(expected, 1e-300),
            mass_kg=current * self.rho,
        )
