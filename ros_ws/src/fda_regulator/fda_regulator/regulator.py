"""The regulator's decision for each step: which source drives the plant and with what u(k).

Only the nominal law exists so far; the case-1 and general-case laws plug in here.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from fda_plant.build import make_reference
from fda_plant.models import make_model
from fda_plant.scenario import Scenario

from .nominal import NominalController

NOMINAL, POST_FAILURE, REGULATOR = 0, 1, 2  # ControlCommand source constants


@dataclass
class Decision:
    """Command and regulator state for step k."""

    step: int
    u: np.ndarray
    y_desired_next: np.ndarray
    source: int
    law: str
    compute_time: float  # s
    sliding_surface: list = field(default_factory=list)
    boundary_layer: list = field(default_factory=list)
    estimator_output: list = field(default_factory=list)
    estimator_error: list = field(default_factory=list)
    converged: bool = False
    convergence_step: int = -1
    search_iterations: int = 0


class Regulator:
    """Per-step control decision from y(k) and the fault status of step k."""

    def __init__(self, scenario: Scenario) -> None:
        self.model = make_model(scenario.plant_model, scenario.plant_params)
        self.nominal = NominalController(self.model, scenario.y_initial)
        self.y_desired = make_reference(scenario)
        self.law = scenario.law

    def decide(self, step: int, y, alarm: bool) -> Decision:
        start = time.perf_counter()
        self.nominal.observe(y)
        target = np.array([self.y_desired[step + 1]])
        u = self.nominal.command(target)
        return Decision(step=step, u=u, y_desired_next=target, source=NOMINAL, law='nominal',
                        compute_time=time.perf_counter() - start)
