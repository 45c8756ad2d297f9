import numpy as np
import pytest
from fda_core.models import NarmaPlant
from fda_plant.plant import SimulatedPlant
from fda_core.nominal import NominalController


def test_controller_4_3_by_hand():
    dt, c, k1, m = 0.01, 5.0, 100.0, 1.0
    ctl = NominalController(NarmaPlant(), y_initial=[0.0, 0.1])
    ctl.observe([0.3])
    u = ctl.command([0.25])[0]
    expected = m / dt * (-(0.3 - dt / m * (c * 0.3 ** 3 + k1 * 0.1)) + 0.25)
    assert u == pytest.approx(expected, rel=1e-14)


def test_deadbeat_on_the_nominal_plant():
    plant = SimulatedPlant(model=NarmaPlant(), y_initial=[0.1, -0.2])
    ctl = NominalController(NarmaPlant(), y_initial=[0.1, -0.2])
    targets = np.sin(np.arange(1, 50) / 7.0) * 0.3
    for target in targets:
        ctl.observe(plant.measure())
        y = plant.step(ctl.command([target]))
        assert y[0] == pytest.approx(target, abs=1e-12)
