"""Supervision of the on-line estimator NF over a run: its warm-up, its restarts and its
divergence, on the tests of :class:`~fda_regulator.supervisor.EstimatorSupervisor`.

After a start NF collects ``warmup`` samples before it drives u(k) (section 4.2.1: the search
starts once the window holds its j samples). Then every step its estimate and identification
error pass the supervisor's tests (finite numbers, the innovation test), and so does the u(k)
the on-line regulator asks for (the actuator limits); a failed test restarts NF on its recent
window. With no restart left NF has diverged: the nominal controller drives (latched until a
fresh estimator starts), and the emergency monitor is told the step. Nothing here knows the
control law.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .online_estimator import OnlineEstimator
from .supervisor import RESTART_SEED_STRIDE, EstimatorSupervisor


class EstimatorSupervision:
    """Decides, step by step, whether NF may drive, must restart, or has diverged.

    Parameters
    ----------
    spec : fda_regulator.spec.SupervisorSpec
        The tests' settings, the fits of a restart and the restarts allowed.
    warmup : int
        Samples NF collects after a start before it drives u(k).
    divergence_steps : int
        The regulated u(k) beyond the actuator limits this many steps in a row: diverged
        (0: that test is off).
    u_limits : (float, float)
        The actuator limits (low, high), input units.

    Attributes
    ----------
    supervisor : EstimatorSupervisor
        The per-step tests and the restart count (``restarts``, ``last_reason``,
        ``last_step``).
    fallback_reason : str
        Why and at which step NF diverged with no restart left: the nominal controller drives
        until a fresh estimator starts. '' while NF may drive.
    fallback_step : int
        The step of that divergence (-1: none).
    diverged_step : int
        The first step of the run NF diverged with no restart left (-1: none); a fresh start
        does not clear it.
    """

    def __init__(self, spec, *, warmup: int, divergence_steps: int = 0,
                 u_limits: Sequence[float] = (-math.inf, math.inf)) -> None:
        self.supervisor = EstimatorSupervisor(spec, divergence_steps=divergence_steps,
                                              u_limits=u_limits)
        self.warmup = warmup
        self.fallback_reason = ''
        self.fallback_step = -1
        self.diverged_step = -1

    def start(self) -> None:
        """A fresh estimator starts: the tests start over, and it may drive again."""
        self.supervisor.start()
        self.fallback_reason = ''

    @property
    def fallen_back(self) -> bool:
        """NF diverged with no restart left: the nominal controller drives."""
        return bool(self.fallback_reason)

    def warming_up(self, estimator: OnlineEstimator) -> bool:
        """NF has fewer than ``warmup`` samples since its start: it does not drive yet."""
        return estimator.samples_seen < self.warmup

    def supervised_estimate(self, k: int, errors: list, estimator: OnlineEstimator,
                            u_held: np.ndarray) -> np.ndarray | None:
        """nfy(k+1) at ``u_held`` = u(k-1), shape (n_c,), from an estimator the tests
        passed: one that failed them (non-finite numbers, the innovation test on e(k) =
        ``errors``, [] if it trained on nothing) is first restarted on its window. None when
        it diverged with no restart left, or a fresh fit on the window is not finite either.
        Needs ``estimator.begin`` for step k."""
        supervisor = self.supervisor
        held_estimate, _ = estimator.estimate(u_held)
        why = supervisor.check_numbers(held_estimate.tolist() + errors, estimator.networks)
        if not why and errors:
            why = supervisor.trained(errors)
        if not why:
            return held_estimate
        if not self.restart(k, why, estimator):
            return None
        held_estimate, _ = estimator.estimate(u_held)
        if supervisor.check_numbers(held_estimate.tolist(), estimator.networks):
            self.diverge(k, why)   # not even a fresh fit on the window is finite
            return None
        return held_estimate

    def check_command(self, k: int, u: np.ndarray, estimator: OnlineEstimator | None) -> None:
        """Take the u(k) the on-line regulator asked for, shape (n_u,): beyond the actuator
        limits ``divergence_steps`` steps in a row, NF restarts. ``estimator`` None (laws
        'tde', 'adrc': a training-free estimate, nothing to restart): diverged at once."""
        why = self.supervisor.check_command(u)
        if why and estimator is None:
            self.diverge(k, why)
        elif why:
            self.restart(k, why, estimator)

    def restart(self, k: int, why: str, estimator: OnlineEstimator) -> bool:
        """Replace the diverged networks by fresh ones fitted on the recent window, restart
        r seeded ``estimator.seed + RESTART_SEED_STRIDE * r``; False (and the nominal
        fallback) when no restart is left."""
        supervisor = self.supervisor
        if supervisor.exhausted:
            self.diverge(k, why)
            return False
        supervisor.restarted(k, why)
        estimator.restart(estimator.seed + RESTART_SEED_STRIDE * supervisor.restarts,
                          supervisor.spec.restart_fits)
        return True

    def diverge(self, k: int, why: str) -> None:
        """NF diverged with no restart left at step ``k``: the nominal controller takes over
        (latched until a fresh estimator starts), and the emergency monitor is told."""
        if not self.fallback_reason:
            self.fallback_reason, self.fallback_step = f'{why} at step {k}', k
        if self.diverged_step < 0:
            self.diverged_step = k
