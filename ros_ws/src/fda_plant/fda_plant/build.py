"""Build the core objects of a run from a validated scenario."""
from __future__ import annotations

import numpy as np

from .models import make_model
from .plant import Failure, SimulatedPlant
from .reference import filtered_reference
from .scenario import Scenario


def make_plant(scenario: Scenario) -> SimulatedPlant:
    """The simulated plant of ``scenario``: nominal model, failures (4.5), noise, limits."""
    model = make_model(scenario.plant_model, scenario.plant_params)
    failures = [Failure(name=f.name, profile=f.time_profile(), dynamics=f.expression,
                        channel=f.channel) for f in scenario.failures]
    return SimulatedPlant(model=model, failures=failures, y_initial=scenario.y_initial,
                          noise_std=scenario.noise_std, u_limits=scenario.u_limits,
                          seed=scenario.seed, state_limit=scenario.state_limit,
                          uncertainty=scenario.uncertainty)


def make_reference(scenario: Scenario) -> np.ndarray:
    """y_d(0) ... y_d(steps + 1) of the scenario's reference model, the same for every output,
    shape (steps + 2, n_outputs)."""
    yd = filtered_reference(scenario.reference_r, scenario.reference_a, scenario.steps,
                            scenario.reference_y_initial)
    n_outputs = make_model(scenario.plant_model, scenario.plant_params).n_outputs
    return np.repeat(yd[:, None], n_outputs, axis=1)
