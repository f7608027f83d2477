"""Mass-balance log of a runout run (volumes in m^3 of flow, i.e. mass / rho).

``initial + entrained * rho_bed / rho - outflow + correction = current``: ``entrained`` is the
bed volume eroded (m^3 of bed), ``outflow`` the volume that left through open boundary faces and
``correction`` the volume of round-off negatives set to zero (logged, never a rescale). One
record per master step, with the relative error of the balance.
"""

from __future__ import annotations

__all__ = ["MassBalance"]


class MassBalance:
    """Running totals of a run's volume sources and sinks."""

    def __init__(self, initial: float, rho: float, rho_bed: float):
        self.initial, self.rho, self.rho_bed = float(initial), float(rho), float(rho_bed)
        self.entrained = self.outflow = self.correction = 0.0

    def add(self, entrained=0.0, outflow=0.0, correction=0.0) -> None:
        """Add one sub-step's entrained bed volume, outflow and correction (m^3)."""
        self.entrained += entrained
        self.outflow += outflow
        self.correction += correction

    def record(self, t: float, substeps: int, current: float) -> dict:
        """The balance at time ``t`` (s) with ``current`` m^3 of flow on the grid."""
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
