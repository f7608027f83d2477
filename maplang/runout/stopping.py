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
    """Speed, energy and time rules; :meth:`check` returns the rule that fired or ``""``.

    Parameters
    ----------
    stop_speed : float
        Speed threshold (m/s); 0 disables the speed rule.
    stop_energy : float
        Fraction of the peak kinetic energy; 0 disables the energy rule.
    t_end : float
        Simulated time limit (s).

    Examples
    --------
    >>> rule = StopRule(stop_speed=0.01, stop_energy=0.01, t_end=300.0)
    >>> rule.observe(1000.0)
    >>> rule.check(10.0, max_speed=2.0, kinetic_energy=5.0)
    'energy'
    """

    def __init__(self, stop_speed: float, stop_energy: float, t_end: float):
        self.stop_speed, self.stop_energy, self.t_end = stop_speed, stop_energy, t_end
        self.ke_peak = 0.0

    def observe(self, kinetic_energy: float) -> None:
        """Update the peak kinetic energy with ``kinetic_energy`` (J).

        Parameters
        ----------
        kinetic_energy : float
            Kinetic energy of the current state (J).

        Returns
        -------
        None

        Examples
        --------
        >>> rule = StopRule(0.0, 0.01, 10.0)
        >>> rule.observe(3.0); rule.observe(2.0)
        >>> rule.ke_peak
        3.0
        """
        self.ke_peak = max(self.ke_peak, kinetic_energy)

    def check(self, t: float, max_speed: float, kinetic_energy: float) -> str:
        """The first rule that holds at this state, in the order speed, energy, t_end.

        Parameters
        ----------
        t : float
            Simulated time (s).
        max_speed : float
            Largest along-slope speed on the grid (m/s).
        kinetic_energy : float
            Kinetic energy of the state (J), compared with the peak seen by :meth:`observe`.

        Returns
        -------
        str
            ``"speed"``, ``"energy"``, ``"t_end"``, or ``""`` when the run goes on.

        Examples
        --------
        >>> rule = StopRule(0.01, 0.01, 300.0)
        >>> rule.observe(1000.0)
        >>> rule.check(10.0, 2.0, 500.0), rule.check(300.0, 2.0, 500.0)
        ('', 't_end')
        >>> rule.check(10.0, 0.001, 500.0)
        'speed'
        """
        if self.stop_speed > 0 and max_speed < self.stop_speed:
            return "speed"
        if self.stop_energy > 0 and kinetic_energy < self.stop_energy * self.ke_peak:
            return "energy"
        if t >= self.t_end - 1e-9:
            return "t_end"
        return ""
