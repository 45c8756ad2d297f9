"""The sliding surface (3.1) of section 3.2.1 and the output target of the first control law
(3.30), per output channel: shared by the regulator's laws, the nominal controllers and the
training of the off-line NN controllers."""
from __future__ import annotations


def sliding_surface(*, y_desired: float, y_desired_prev: float, y: float, y_prev: float,
                    a: float, dt: float) -> float:
    """S(k) of (3.1)/(4.4) (plant units/s)."""
    return ((y_desired - y_desired_prev) / dt - (y - y_prev) / dt
            + a * (y_desired - y))


def first_law_target(*, y_desired_next: float, y_desired: float, y: float, a: float,
                     dt: float) -> float:
    """Ybar(k) (a + 1/dt)^-1 of (3.4)/(3.30): the y(k+1) that puts S(k+1) = 0."""
    y_bar = (y_desired_next - y_desired + y) / dt + a * y_desired_next
    return y_bar / (a + 1.0 / dt)
