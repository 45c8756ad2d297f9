"""The emergency of Fig. 3.2: the plant has left the region the regulator can control.

Three signs, checked every regulated step: a sliding surface S(k) (3.1) beyond its bound, the
control law asking for an input at or beyond an actuator limit ``saturation_steps`` steps in a
row, or an on-line estimator that diverged with no restart left. The first sign latches the
emergency for the rest of the run: nothing here clears it.
"""
from __future__ import annotations

from typing import Sequence


class EmergencyMonitor:
    """Latches the first sign that the plant left the controllable region (Fig. 3.2).

    Parameters
    ----------
    surface_bound : float
        Bound of |S(k)| of every controlled output (plant units/s); beyond it (or NaN): an
        emergency.
    saturation_steps : int
        Steps in a row with some u_i(k) at or beyond an actuator limit that make an emergency.
    u_limits : (float, float)
        The actuator limits (low, high), input units.

    Attributes
    ----------
    reason : str
        Why and at which step the emergency came; '' while there is none. Latched.
    step : int
        The step of the emergency, -1 while there is none.
    saturated_run : int
        Steps in a row so far with u(k) at or beyond a limit.
    """

    def __init__(self, *, surface_bound: float, saturation_steps: int,
                 u_limits: Sequence[float]) -> None:
        self.surface_bound = surface_bound
        self.saturation_steps = saturation_steps
        self.u_limits = u_limits
        self.saturated_run = 0
        self.reason = ''
        self.step = -1

    @property
    def active(self) -> bool:
        return bool(self.reason)

    def update(self, k: int, sliding_surface: Sequence[float], u_raw, *,
               diverged_step: int = -1) -> str:
        """Take step ``k``: S(k) of each controlled output, shape (n_c,); ``u_raw``, shape
        (n_u,), the u(k) the law asked for, before the actuator limits bind it; and the step
        the estimator diverged with no restart left (-1: it has not). Returns :attr:`reason`.

        The saturation run counts every step, the emergency latched or not. Of several signs
        at once the reason names the first of: |S|, saturation, divergence.
        """
        low, high = self.u_limits
        # plain floats: a few numpy calls here would cost more than the nominal law itself.
        # At a limit counts (the search clips inside the limits), NaN counts as beyond.
        at_limit = any(not low < v < high for v in u_raw.tolist())
        self.saturated_run = self.saturated_run + 1 if at_limit else 0
        if self.reason:
            return self.reason
        reason = ''
        if any(not abs(s) <= self.surface_bound for s in sliding_surface):
            reason = f'|S| exceeded {self.surface_bound:g} at step {k}'
        elif self.saturated_run >= self.saturation_steps:
            reason = f'actuator at its limit for {self.saturated_run} steps at step {k}'
        elif diverged_step >= 0:
            reason = f'estimator diverged at step {diverged_step}'
        if reason:
            self.reason, self.step = reason, k
        return self.reason
