"""Stopping rules of a runout run, checked after every master step.

The first rule that holds ends the run (its name is ``RunoutResult.stop_reason``):

* ``"speed"``: the largest along-slope speed is below ``stop_speed`` (m/s; 0 disables);
* ``"energy"``: the kinetic energy ``rho dx^2 sum(h |v|^2 / 2)`` is below ``stop_energy``
  (0 disables) times its peak so far -- AvaFrame com1DFA's ``stopCrit = 0.01``;
* ``"t_end"``: the simulated time reached ``t_end``.

Why the energy rule: a film left on a slope steeper than ``delta`` has no static equilibrium;
under Voellmy its speed tends to the terminal speed ``sqrt(xi h (sin - mu cos))`` of its
thickness, so a draining tail keeps moving at ~1-10 m/s however thin it gets (measured: the
avaKot tail on 35-70 deg cliffs at 6-10 m/s with 1/2000 of the peak energy). The speed rule
alone rarely fires on real terrain. On slopes below ``delta`` the face lock holds a film still.
"""

from __future__ import annotations

__all__ = ["StopRule"]


class StopRule:
    """Speed, energy and time rules; :meth:`check` returns the rule that fired or ``""``."""

    def __init__(self, stop_speed: float, stop_energy: float, t_end: float):
        self.stop_speed, self.stop_energy, self.t_end = stop_speed, stop_energy, t_end
        self.ke_peak = 0.0

    def observe(self, kinetic_energy: float) -> None:
        self.ke_peak = max(self.ke_peak, kinetic_energy)

    def check(self, t: float, max_speed: float, kinetic_energy: float) -> str:
        if self.stop_speed > 0 and max_speed < self.stop_speed:
            return "speed"
        if self.stop_energy > 0 and kinetic_energy < self.stop_energy * self.ke_peak:
            return "energy"
        if t >= self.t_end - 1e-9:
            return "t_end"
        return ""
