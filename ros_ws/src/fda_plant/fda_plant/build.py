"""Build the plant's core objects from its setup (:class:`fda_plant.spec.PlantSetup`)."""
from __future__ import annotations

import numpy as np

from .motor import BrakeLoad, DcMotorParams, MotorPlant
from .plant import Failure, SimulatedPlant
from .reference import filtered_reference
from .spec import PlantSetup


def make_plant(setup: PlantSetup):
    """The simulated plant of ``setup``: nominal model, failures (4.5), noise, limits; for
    a 'dc_motor' plant the motor of chapter V with its dynamometer loads
    (:class:`fda_plant.motor.MotorPlant`)."""
    model = setup.plant.make_model()
    if setup.plant.model == 'dc_motor':
        params = DcMotorParams(dt=setup.plant.dt, **setup.plant.motor)
        loads = [BrakeLoad(name=f.name, profile=f.time_profile(), fraction=f.expression)
                 for f in setup.failures]
        return MotorPlant(model=model, params=params, loads=loads,
                          noise_std=setup.noise.std, u_limits=setup.plant.u_limits,
                          seed=setup.run.seed, sensor_faults=setup.sensor_faults)
    failures = [Failure(name=f.name, profile=f.time_profile(), dynamics=f.expression,
                        channel=f.channel) for f in setup.failures]
    return SimulatedPlant(model=model, failures=failures, y_initial=setup.plant.y_initial,
                          noise_std=setup.noise.std, noise_bursts=setup.noise.bursts,
                          u_limits=setup.plant.u_limits,
                          seed=setup.run.seed, state_limit=setup.plant.state_limit,
                          uncertainty=setup.plant.uncertainty,
                          sensor_faults=setup.sensor_faults)


def make_reference(setup) -> np.ndarray:
    """y_d(0) ... y_d(steps + 1) of the reference model of ``setup`` (any setup with run,
    plant and reference: the plant's, the detection's, the regulator's), shape
    (steps + 2, n_outputs): one r(k) per output when the scenario lists them, else the same
    trajectory for every output."""
    n_outputs = setup.plant.make_model().n_outputs
    rs = setup.reference.r_per_output or (setup.reference.r,)
    columns = [filtered_reference(r, setup.reference.a, setup.run.steps,
                                  setup.reference.y_initial) for r in rs]
    yd = np.stack(columns, axis=1)
    return yd if yd.shape[1] == n_outputs else np.repeat(yd, n_outputs, axis=1)
