"""Build the core objects of a run from a validated scenario."""
from __future__ import annotations

import numpy as np

from .plant import Failure, SimulatedPlant
from .reference import filtered_reference
from .scenario import Scenario
from .motor import BrakeLoad, DcMotorParams, MotorPlant


def make_plant(scenario: Scenario):
    """The simulated plant of ``scenario``: nominal model, failures (4.5), noise, limits; for
    a 'dc_motor' plant the motor of chapter V with its dynamometer loads
    (:class:`fda_plant.motor.MotorPlant`)."""
    model = scenario.model()
    if scenario.plant_model == 'dc_motor':
        params = DcMotorParams(dt=scenario.dt, **scenario.motor)
        loads = [BrakeLoad(name=f.name, profile=f.time_profile(), fraction=f.expression)
                 for f in scenario.failures]
        return MotorPlant(model=model, params=params, loads=loads,
                          noise_std=scenario.noise_std, u_limits=scenario.u_limits,
                          seed=scenario.seed, sensor_faults=scenario.sensor_faults)
    failures = [Failure(name=f.name, profile=f.time_profile(), dynamics=f.expression,
                        channel=f.channel) for f in scenario.failures]
    return SimulatedPlant(model=model, failures=failures, y_initial=scenario.y_initial,
                          noise_std=scenario.noise_std, noise_bursts=scenario.noise_bursts,
                          u_limits=scenario.u_limits,
                          seed=scenario.seed, state_limit=scenario.state_limit,
                          uncertainty=scenario.uncertainty,
                          sensor_faults=scenario.sensor_faults)


def make_reference(scenario: Scenario) -> np.ndarray:
    """y_d(0) ... y_d(steps + 1) of the scenario's reference model, shape
    (steps + 2, n_outputs): one r(k) per output when the scenario lists them, else the same
    trajectory for every output."""
    n_outputs = scenario.model().n_outputs
    rs = scenario.reference_r_per_output or (scenario.reference_r,)
    columns = [filtered_reference(r, scenario.reference_a, scenario.steps,
                                  scenario.reference_y_initial) for r in rs]
    yd = np.stack(columns, axis=1)
    return yd if yd.shape[1] == n_outputs else np.repeat(yd, n_outputs, axis=1)
