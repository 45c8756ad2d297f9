"""Simulated damped pendulum joint driven by torque: a second ros2_control plant (issue 19).

A rigid pendulum of mass m at distance l from its joint, hanging at theta = 0, driven by a
joint torque tau through an actuator of gain ``torque_gain``:

    m l^2 theta'' = tau_eff - b theta' - c sign(theta') - m g l sin(theta),
    tau_eff = torque_gain * clip(tau, -tau_max, tau_max),

with viscous friction b and Coulomb (dry) friction c. Unlike the DC motor of chapter V it is
nonlinear in its working range (sin(theta)), and nothing in the text models it: it is the plant
"the project has never seen" of issue 19. Its failures act through its own parameters, as a
user would inject them into a driver: a torque loss (``torque_gain`` drops below 1) and an
added friction (b or c grows), each abrupt or incipient from an onset time, so that a run is
reproducible. No rclpy here: :mod:`fda_plant.pendulum_driver_node` is a thin wrapper.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from .profiles import FailureProfile

STEP_BOUND = 0.1   # the RK4 step h keeps h (omega_n + b / (m l^2)) at or below this


class FieldValueError(ValueError):
    """A bad value of one field of a dataclass; ``field`` names it, ``reason`` says why.

    The message is ``'<field> <reason>'``, so it names the field first."""

    def __init__(self, name: str, reason: str) -> None:
        self.field = name
        self.reason = reason
        super().__init__(f'{name} {reason}')


def _check_bounds(obj) -> None:
    """Refuse a field of dataclass ``obj`` that is not finite or outside the ``low``/``high``
    of its metadata (``low_open``: the low bound itself excluded)."""
    for f in dataclasses.fields(obj):
        meta = f.metadata
        if 'low' not in meta:
            continue
        value = getattr(obj, f.name)
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise FieldValueError(f.name, f'must be a number, got {value!r}')
        low, high = meta['low'], meta['high']
        above = value > low if meta.get('low_open') else value >= low
        if not (math.isfinite(value) and above and value <= high):
            side = '(' if meta.get('low_open') else '['
            raise FieldValueError(f.name, f'must be in {side}{low:g}, {high:g}], got {value!r}')


def _bounded(default, low: float, high: float, doc: str, *, low_open: bool = False):
    """A dataclass field with its bounds and its one-line description (with units)."""
    return field(default=default, metadata={'low': low, 'high': high, 'low_open': low_open,
                                            'doc': doc})


@dataclass(frozen=True)
class PendulumParams:
    """Constants of the pendulum, its sensor and its simulation (SI units).

    The defaults make a pendulum that is clearly nonlinear over the working range: natural
    frequency sqrt(g/l) = 4.43 rad/s (small-angle period 1.42 s, 1.89 s at a 2 rad swing),
    inertia m l^2 = 0.25 kg*m^2, gravity torque m g l = 4.905 N*m at 90 degrees (so that
    ``tau_max`` = 10 N*m can hold it at any angle below the horizontal, or swing it over the
    top), damping ratio b / (2 m l^2 sqrt(g/l)) = 0.23 (damped: a bounded excitation near the
    resonance does not swing it over the top), and the angle read to 2e-4 rad (a 15-bit
    encoder's 1.9e-4 rad per count).

    Parameters
    ----------
    mass : float
        Mass m of the bob (kg), > 0.
    length : float
        Distance l from the joint to the bob (m), > 0.
    damping : float
        Viscous friction b of the joint (N*m*s/rad), >= 0.
    coulomb : float
        Coulomb (dry) friction c of the joint (N*m), >= 0; the joint sticks while the other
        torques stay within it.
    gravity : float
        Gravity g (m/s^2), > 0.
    tau_max : float
        Torque limit of the actuator (N*m), symmetric, > 0.
    noise_std_position : float
        Standard deviation of the Gaussian noise on the measured angle (rad), >= 0.
    noise_std_velocity : float
        Standard deviation of the Gaussian noise on the measured velocity (rad/s), >= 0.
    substeps : int
        RK4 steps per sample, at least; more are taken when h = dt / substeps would make
        h (sqrt(g/l) + b / (m l^2)) exceed :data:`STEP_BOUND` (a large added friction).
    dt : float
        Sampling period (s), > 0; 0.01 s, 100 Hz.
    """

    mass: float = _bounded(1.0, 0.0, 1e6, 'mass of the bob (kg)', low_open=True)
    length: float = _bounded(0.5, 0.0, 1e3, 'joint to bob distance (m)', low_open=True)
    damping: float = _bounded(0.5, 0.0, 1e6, 'viscous friction b (N*m*s/rad)')
    coulomb: float = _bounded(0.0, 0.0, 1e6, 'Coulomb friction c (N*m)')
    gravity: float = _bounded(9.81, 0.0, 1e3, 'gravity g (m/s^2)', low_open=True)
    tau_max: float = _bounded(10.0, 0.0, 1e6, 'actuator torque limit (N*m)', low_open=True)
    noise_std_position: float = _bounded(2e-4, 0.0, 1e3, 'angle noise (rad)')
    noise_std_velocity: float = _bounded(2e-3, 0.0, 1e3, 'velocity noise (rad/s)')
    substeps: int = _bounded(10, 1, 100000, 'RK4 steps per sample, at least')
    dt: float = _bounded(0.01, 0.0, 10.0, 'sampling period (s)', low_open=True)

    def __post_init__(self) -> None:
        _check_bounds(self)
        if not isinstance(self.substeps, numbers.Integral):
            raise FieldValueError('substeps', f'must be an integer, got {self.substeps!r}')

    @property
    def inertia(self) -> float:
        """m l^2 (kg*m^2)."""
        return self.mass * self.length ** 2

    @property
    def gravity_torque(self) -> float:
        """m g l, the gravity torque at 90 degrees (N*m)."""
        return self.mass * self.gravity * self.length

    @property
    def natural_frequency(self) -> float:
        """sqrt(g / l), the small-angle natural frequency (rad/s)."""
        return math.sqrt(self.gravity / self.length)


@dataclass(frozen=True)
class PendulumFailures:
    """The failure schedule of the pendulum, through its own parameters.

    Each failure has the time profile beta of (4.2) (:class:`fda_plant.profiles.FailureProfile`)
    from an onset time in s after the start (rounded to the nearest sample): abrupt
    (beta = 1 from the onset) when its time constant is 0, incipient
    (beta = 1 - exp(-(t - onset) / time constant)) otherwise. Defaults: no failure.

    Parameters
    ----------
    torque_gain : float
        Gain of the actuator once the torque loss is complete, in [0, 1]; 1: no loss. The
        gain in force is 1 + beta (torque_gain - 1).
    torque_loss_onset : float
        Onset of the torque loss (s after the start), >= 0.
    torque_loss_tau : float
        Time constant of an incipient torque loss (s); 0: abrupt.
    damping_added : float
        Viscous friction added once the friction failure is complete (N*m*s/rad), >= 0; the
        viscous friction in force is b + beta damping_added.
    coulomb_added : float
        Coulomb friction added once the friction failure is complete (N*m), >= 0.
    friction_onset : float
        Onset of the added friction (s after the start), >= 0.
    friction_tau : float
        Time constant of an incipient added friction (s); 0: abrupt.
    """

    torque_gain: float = _bounded(1.0, 0.0, 1.0, 'actuator gain after the torque loss (1)')
    torque_loss_onset: float = _bounded(0.0, 0.0, 1e6, 'onset of the torque loss (s)')
    torque_loss_tau: float = _bounded(0.0, 0.0, 1e6, 'time constant of the torque loss (s), '
                                      '0: abrupt')
    damping_added: float = _bounded(0.0, 0.0, 10.0, 'viscous friction added (N*m*s/rad)')
    coulomb_added: float = _bounded(0.0, 0.0, 10.0, 'Coulomb friction added (N*m)')
    friction_onset: float = _bounded(0.0, 0.0, 1e6, 'onset of the added friction (s)')
    friction_tau: float = _bounded(0.0, 0.0, 1e6, 'time constant of the added friction (s), '
                                   '0: abrupt')

    def __post_init__(self) -> None:
        _check_bounds(self)

    def profiles(self, dt: float) -> tuple:
        """(torque loss, added friction) time profiles in samples of ``dt`` s."""
        return (_profile(self.torque_loss_onset, self.torque_loss_tau, dt),
                _profile(self.friction_onset, self.friction_tau, dt))

    def effects(self, k: int, *, dt: float) -> tuple:
        """(torque gain (1), added viscous friction (N*m*s/rad), added Coulomb friction (N*m))
        in force over sample ``k`` (from t = k dt to (k + 1) dt)."""
        loss, friction = self.profiles(dt)
        beta, gamma = loss(k), friction(k)
        return (1.0 + beta * (self.torque_gain - 1.0), gamma * self.damping_added,
                gamma * self.coulomb_added)


def _profile(onset: float, tau: float, dt: float) -> FailureProfile:
    """The (4.2) profile of a failure at ``onset`` s with time constant ``tau`` s (0: abrupt),
    in samples of ``dt`` s."""
    k = round(onset / dt)
    if tau == 0.0:
        return FailureProfile('abrupt', k)
    return FailureProfile('incipient', k, alpha=dt / tau)


def failure_fields() -> tuple:
    """(name, default, low, high, description) of every field of :class:`PendulumFailures`:
    what a driver takes as run-time parameters, with the bounds it must keep to."""
    return tuple((f.name, f.default, f.metadata['low'], f.metadata['high'], f.metadata['doc'])
                 for f in dataclasses.fields(PendulumFailures))


def _accel(theta: float, omega: float, drive: float, damping: float, inertia: float,
           mgl: float) -> float:
    """theta'' (rad/s^2) under the torque ``drive`` (N*m, Coulomb friction included)."""
    return (drive - damping * omega - mgl * math.sin(theta)) / inertia


def _rk4(theta: float, omega: float, drive: float, damping: float, h: float,
         inertia: float, mgl: float) -> tuple:
    """One classical RK4 step of size ``h`` (s) of (theta, omega) under a held ``drive``."""
    a1 = _accel(theta, omega, drive, damping, inertia, mgl)
    w2 = omega + 0.5 * h * a1
    a2 = _accel(theta + 0.5 * h * omega, w2, drive, damping, inertia, mgl)
    w3 = omega + 0.5 * h * a2
    a3 = _accel(theta + 0.5 * h * w2, w3, drive, damping, inertia, mgl)
    w4 = omega + h * a3
    a4 = _accel(theta + h * w3, w4, drive, damping, inertia, mgl)
    return (theta + h / 6.0 * (omega + 2.0 * w2 + 2.0 * w3 + w4),
            omega + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4))


class Pendulum:
    """The damped pendulum joint, sampled every ``params.dt`` s.

    The commanded torque and the failures' effects are held over a sample (zero-order hold);
    RK4 steps integrate it. Coulomb friction is constant over an RK4 step, opposing the motion
    (or, at rest, the torque that would start it): it stops the joint, never reverses it, and
    holds it at rest while the other torques stay within it.

    Parameters
    ----------
    params : PendulumParams
        Constants of the pendulum and its sensor.
    failures : PendulumFailures
        The failure schedule; replace it at run time with :meth:`update_failures`.
    seed : int or None
        Seed of the measurement noise (``numpy.random.default_rng``).
    angle : float
        Initial angle theta(0) (rad); 0 hangs down.
    velocity : float
        Initial velocity theta'(0) (rad/s).
    """

    def __init__(self, params: PendulumParams = PendulumParams(), *,
                 failures: PendulumFailures = PendulumFailures(), seed: int | None = 0,
                 angle: float = 0.0, velocity: float = 0.0) -> None:
        for name, value in (('angle', angle), ('velocity', velocity)):
            if not math.isfinite(value):
                raise FieldValueError(name, f'must be finite, got {value!r}')
        self.params = params
        self._rng = np.random.default_rng(seed)
        self._inertia = params.inertia
        self._mgl = params.gravity_torque
        self.theta = float(angle)      # true angle (rad)
        self.omega = float(velocity)   # true velocity (rad/s)
        self.k = 0                     # samples stepped
        self.effort = 0.0              # last applied (clipped) command torque (N*m)
        self.clamped = 0               # samples whose command was clipped
        self.failures = failures
        self.effects = (1.0, 0.0, 0.0)  # failure effects over the last sample

    @property
    def failures(self) -> PendulumFailures:
        """The failure schedule in force."""
        return self._failures

    @failures.setter
    def failures(self, failures: PendulumFailures) -> None:
        if not isinstance(failures, PendulumFailures):
            raise TypeError(f'failures must be PendulumFailures, got {type(failures).__name__}')
        self._failures = failures

    def update_failures(self, **changes) -> PendulumFailures:
        """Replace fields of the failure schedule (their names and values as in
        :class:`PendulumFailures`); onsets stay in s after the start, so a failure whose onset
        has passed acts from the next sample (an incipient one as developed as its profile
        says). Returns the new schedule.

        Raises
        ------
        FieldValueError
            A bad value (named); the schedule in force is kept.
        TypeError
            A name that is not a field.
        """
        self.failures = dataclasses.replace(self._failures, **changes)
        return self._failures

    @property
    def time(self) -> float:
        """Time since the start (s): samples stepped x dt."""
        return self.k * self.params.dt

    @property
    def effective_torque(self) -> float:
        """tau_eff = torque gain x the applied command over the last sample (N*m), true: what
        acted on the joint (:attr:`effort`, the driver's own account, does not see a torque
        loss)."""
        return self.effects[0] * self.effort

    def clip(self, torque: float) -> float:
        """The command limited to +/- ``tau_max`` (N*m)."""
        limit = self.params.tau_max
        return min(max(float(torque), -limit), limit)

    def step(self, torque: float) -> None:
        """Advance one sample of ``dt`` s under the commanded torque.

        Parameters
        ----------
        torque : float
            Commanded joint torque (N*m), held over the sample; clipped to +/- ``tau_max``.

        Raises
        ------
        ValueError
            If the torque is not finite (the state would be lost).
        """
        if not math.isfinite(torque):
            raise ValueError(f'torque must be finite, got {torque!r}')
        applied = self.clip(torque)
        if applied != torque:
            self.clamped += 1
        self.effort = applied
        self.effects = self._failures.effects(self.k, dt=self.params.dt)
        gain, damping_added, coulomb_added = self.effects
        p = self.params
        damping, coulomb = p.damping + damping_added, p.coulomb + coulomb_added
        n = self.substeps(damping)
        h = p.dt / n
        theta, omega = self.theta, self.omega
        for _ in range(n):
            theta, omega = self._substep(theta, omega, gain * applied, damping, coulomb, h)
        self.theta, self.omega = theta, omega
        self.k += 1

    def substeps(self, damping: float) -> int:
        """RK4 steps per sample under the viscous friction ``damping`` (N*m*s/rad): at least
        ``params.substeps``, and enough for h (sqrt(g/l) + b / (m l^2)) <= :data:`STEP_BOUND`."""
        p = self.params
        rate = p.natural_frequency + damping / self._inertia
        return max(p.substeps, math.ceil(p.dt * rate / STEP_BOUND))

    def _substep(self, theta: float, omega: float, torque: float, damping: float,
                 coulomb: float, h: float) -> tuple:
        """One RK4 step with the Coulomb friction held: stick, or slip opposing the motion."""
        if coulomb and omega == 0.0:
            drive = torque - self._mgl * math.sin(theta)
            if abs(drive) <= coulomb:          # static friction holds the joint
                return theta, 0.0
            sign = math.copysign(1.0, drive)
        else:
            sign = math.copysign(1.0, omega) if omega else 0.0
        theta, new = _rk4(theta, omega, torque - coulomb * sign, damping, h, self._inertia,
                          self._mgl)
        if coulomb and new * sign < 0.0:       # dry friction stops the joint, never reverses it
            new = 0.0
        return theta, new

    def measure(self) -> tuple:
        """(angle (rad), velocity (rad/s)) measured: the true ones plus Gaussian noise of
        ``noise_std_position`` and ``noise_std_velocity``."""
        p = self.params
        theta, omega = self.theta, self.omega
        if p.noise_std_position:
            theta += p.noise_std_position * self._rng.standard_normal()
        if p.noise_std_velocity:
            omega += p.noise_std_velocity * self._rng.standard_normal()
        return theta, omega

    def run(self, torques) -> np.ndarray:
        """Apply a sequence of torques (N*m); return the measurements after each sample,
        shape (n, 2): angle (rad), velocity (rad/s)."""
        out = np.empty((len(torques), 2))
        for i, torque in enumerate(torques):
            self.step(float(torque))
            out[i] = self.measure()
        return out
