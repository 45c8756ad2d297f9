"""Failure time profiles beta(k - T) of (4.2) and (4.5)."""
from __future__ import annotations

import math
from dataclasses import dataclass

PROFILES = ('abrupt', 'incipient')


@dataclass(frozen=True)
class FailureProfile:
    """Time profile of one failure mode.

    Parameters
    ----------
    kind : {'abrupt', 'incipient'}
        abrupt: beta = U(k - T); incipient: beta = (1 - exp(-alpha (k - T))) U(k - T).
    onset : int
        T, the first step (in samples) at which the failure acts on y(k + 1).
    alpha : float
        Evolution rate of an incipient failure (1/sample); unused for abrupt.
    """

    kind: str
    onset: int
    alpha: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in PROFILES:
            raise ValueError(f'unknown profile {self.kind!r}; one of {PROFILES}')

    def __call__(self, k: int) -> float:
        if k < self.onset:  # U(k - T) with U(0) = 1
            return 0.0
        if self.kind == 'abrupt':
            return 1.0
        return 1.0 - math.exp(-self.alpha * (k - self.onset))
