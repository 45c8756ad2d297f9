"""Supervision of the on-line estimator: when it has diverged, and the window it restarts on.

The on-line estimator NF of the failure dynamics (section 3.2.1, the LM window of 4.2) is
trained every step on fy(k) = y(k) - N^y(k). It can diverge: its weights overflow, it drives
u(k) beyond the actuator limits, or it learns a slope in u(k) that the plant does not have and
the search follows it away. Each leaves a trace in the identification error
e(k) = fy(k) - nfy(k), the estimator's own one-step prediction error before it trains on the
sample (Fig. 4.4 of the text): noise-sized while the estimator is right, and growing sample
after sample once the closed loop runs away on a wrong estimate. The supervisor watches e(k)
(an innovation test: |e(k)| against its running RMS) and the estimator's numbers, and calls
for a restart: fresh weights, fitted at once on the recent window of patterns, so the restart
needs no fresh warm-up while the plant waits. Nothing here knows the control law.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

# The seed of restart r of estimator i is scenario seed + i + RESTART_SEED_STRIDE * r: far from
# the seeds of the first start (seed + i), so a restart never redraws the weights that diverged.
RESTART_SEED_STRIDE = 7919


class InnovationTest:
    """|e(k)| against its running RMS, per controlled output, for the settings ``spec``
    (:class:`fda_regulator.spec.SupervisorSpec`).

    The running mean of e(k)^2 starts as the plain mean of the first ``settle_samples``
    samples, then follows an exponential average of ``innovation_memory`` samples of
    min(e^2, (factor * rms)^2).
    """

    def __init__(self, spec) -> None:
        self.spec = spec
        self.reset()

    def reset(self) -> None:
        """Forget the running mean (a fresh estimator has errors of its own)."""
        self._mean_square = None
        self._samples = 0
        self._run = 0              # samples beyond the bound in a row
        self._run_first = 0.0      # the largest e^2 of the run's first sample
        self._run_largest = 0.0    # ... and of all its samples

    def update(self, errors) -> bool:
        """Take e(k) (shape (n_c,), finite) of one trained sample; True once the test failed
        ``innovation_steps`` samples in a row (the run then starts anew)."""
        spec = self.spec
        square = np.square(np.asarray(errors, dtype=float))
        self._samples += 1
        if self._mean_square is None or self._samples <= spec.settle_samples:
            n = self._samples
            self._mean_square = square if self._mean_square is None else (
                self._mean_square * (n - 1) + square) / n
            return False
        if spec.innovation_factor <= 0:
            return False
        bound_square = spec.innovation_factor ** 2 * self._mean_square
        # e > factor * rms (on squares; a zero running mean fails on any error)
        largest = float(np.max(square))
        if bool(np.any(square > bound_square)):
            if self._run == 0:
                self._run_first = self._run_largest = largest
            self._run += 1
            self._run_largest = max(self._run_largest, largest)
        else:
            self._run = 0
        weight = 1.0 / spec.innovation_memory
        self._mean_square = (1.0 - weight) * self._mean_square + weight * np.minimum(
            square, bound_square)
        # ... on innovation_steps samples in a row, grown past the first of them on the way: a
        # runaway's errors grow, noise or not, while the jump a new failure makes is the
        # largest and shrinks as the estimator learns it
        if self._run >= spec.innovation_steps and self._run_largest > self._run_first:
            self._run = 0
            return True
        return False


class PatternWindow:
    """The last ``size`` training patterns (x, target) of a back-propagation estimator, for a
    restart on the recent window (the LM estimator keeps its own window)."""

    def __init__(self, size: int) -> None:
        self._patterns: deque = deque(maxlen=max(1, int(size)))

    def add(self, x, target) -> None:
        self._patterns.append((np.array(x, dtype=float), np.array(target, dtype=float)))

    def __iter__(self):
        return iter(self._patterns)

    def __len__(self) -> int:
        return len(self._patterns)


class EstimatorSupervisor:
    """Decides, step by step, whether the on-line estimator must restart, and keeps count.

    Call :meth:`start` when a fresh estimator starts (the first alarm, a new unanticipated
    episode), :meth:`trained` with each sample's identification error, :meth:`check_numbers`
    and :meth:`check_command` as the step goes; each returns the reason for a restart ('' if
    none). :meth:`restarted` records one that was made.
    """

    def __init__(self, spec, *, divergence_steps: int = 0,
                 u_limits=(-math.inf, math.inf)) -> None:
        self.spec = spec
        self.innovation = InnovationTest(spec)
        self.divergence_steps = int(divergence_steps)
        self.u_limits = u_limits
        self.restarts = 0
        self.last_reason = ''      # why and at which step the last restart came
        self.last_step = -1
        self._beyond_run = 0

    def start(self) -> None:
        self.innovation.reset()
        self._beyond_run = 0

    @property
    def exhausted(self) -> bool:
        """No restart left: a further divergence latches the nominal controller."""
        return self.restarts >= self.spec.max_restarts

    def trained(self, errors) -> str:
        """e(k) of the sample just trained on (finite): the innovation test's verdict."""
        if self.innovation.update(errors):
            return (f'identification error beyond {self.spec.innovation_factor:g} x its RMS '
                    f'for {self.spec.innovation_steps} samples')
        return ''

    @staticmethod
    def check_numbers(values, networks) -> str:
        """Non-finite estimates or errors, or weights of any network: diverged."""
        if not all(map(math.isfinite, values)) or not all(_finite(net) for net in networks):
            return 'estimator weights or output not finite'
        return ''

    def check_command(self, u) -> str:
        """The regulated u(k) beyond the actuator limits ``divergence_steps`` steps in a row
        (NaN counts as beyond): its estimator has diverged."""
        low, high = self.u_limits
        beyond = any(not low <= v <= high for v in np.asarray(u, dtype=float).tolist())
        self._beyond_run = self._beyond_run + 1 if beyond else 0
        if self.divergence_steps and self._beyond_run >= self.divergence_steps:
            return f'|u| beyond the actuator limits for {self._beyond_run} steps'
        return ''

    def restarted(self, step: int, reason: str) -> None:
        """Count a restart; the tests start over. The innovation test's running RMS starts
        over too: it was set while the failure may have been absent (an early alarm) or
        another one, and a running mean far below the errors the new dynamics give would fail
        the test again every ``innovation_steps`` samples, a restart storm."""
        self.restarts += 1
        self.last_reason, self.last_step = f'{reason} at step {step}', step
        self.start()


def _finite(net) -> bool:
    """All weights of an on-line estimator (back-propagation MLP or LM window) finite."""
    finite = getattr(net, 'finite', None) or net.network.finite
    return bool(finite())
