"""The command a simulated driver holds (fda_plant.driver_command.HeldCommand)."""
import math

from fda_plant.driver_command import HeldCommand


def test_the_last_finite_command_is_held_and_the_rest_counted():
    held = HeldCommand()
    assert held.value == 0.0 and held.received == 0
    assert held.take([2.5, 9.0])                  # element 0 only
    assert not held.take([]) and not held.take([math.nan]) and not held.take([math.inf])
    assert (held.value, held.received, held.ignored) == (2.5, 1, 3)
    assert held.take([-1.0]) and held.value == -1.0
