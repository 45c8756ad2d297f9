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
    origin : int or None
        Step the incipient exponential counts from, (1 - exp(-alpha (k - origin))) U(k - T);
        None: T. Section 4.3.1 writes T2 = 103 with exp(-0.05 (k - 100)).
    """

    kind: str
    onset: int
    alpha: float = 0.0
    origin: int | None = None

    def __post_init__(self) -> None:
        if self.kind not in PROFILES:
            raise ValueError(f'unknown profile {self.kind!r}; one of {PROFILES}')

    def __call__(self, k: int) -> float:
        if k < self.onset:  # U(k - T) with U(0) = 1
            return 0.0
        if self.kind == 'abrupt':
            return 1.0
        origin = self.onset if self.origin is None else self.origin
        return 1.0 - math.exp(-self.alpha * (k - origin))
