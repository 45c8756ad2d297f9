"""Simulated DC motor and dynamometer brake of the hardware experiment (chapter V).

The test bed of chapter V: a BALDOR 1/2 hp DC motor driven by a DC amplifier, loaded by a
MAGTROL hysteresis dynamometer, its speed read by a DS1102 encoder channel (24-bit counter) and
sampled by the DSP every 0.01 s. The text gives only the reduced model (5.1); this module
simulates the full armature-controlled motor with the armature inductance,

    La di/dt = V - Ra i - Kb w,
    J dw/dt = Km i - f w - T_brake,
    dtheta/dt = w,

so that (5.1) is its limit for a negligible electrical time constant. The motor constants of
:class:`DcMotorParams` are assumptions (typical of a 90 V, 1750 rpm, 1/2 hp permanent-magnet
motor), not values from the text. :class:`MotorPlant` wraps the motor, its dynamometer loads and
the identified nominal model (5.3) into the simulated plant of the chapter V scenarios. No rclpy
here: the driver node is a thin wrapper.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
import dataclasses

import numpy as np
from .sensors import apply_sensor_faults
from fda_core.errors import ExpressionError

RPM = 2.0 * math.pi / 60.0   # rad/s per rpm
COUNTER_BITS = 24            # DS1102 encoder interface counter
DSP_VOLTS = 2000.0           # V per D/A unit of the excitation (5.4): its peak 0.03 -> 60 V
VELOCITY_SOURCES = ('instant', 'count_difference')


@dataclass(frozen=True)
class DcMotorParams:
    """Constants of the motor, the encoder and the simulation (SI units).

    The defaults are assumptions for a 1/2 hp, 90 V, 1750 rpm permanent-magnet DC motor; the
    text names the motor (BALDOR, 1/2 hp) but gives none of its constants. With them: rated
    current about 5 A (0.45 N*m/A x 5 A = 2.0 N*m x 183 rad/s = 0.37 kW = 1/2 hp), no-load
    speed at 90 V 1902 rpm, speed at rated load 1761 rpm, electrical time constant
    La/Ra = 3.3 ms, mechanical time constant J Ra / (Ra f + Kb Km) = 29.5 ms (overdamped).

    Parameters
    ----------
    ra : float
        Armature resistance Ra (ohm); assumed 1.5.
    la : float
        Armature inductance La (H); assumed 2e-4, an electrical time constant far below the
        sample, the "negligible time constant of the armature" of (5.1).
    km : float
        Torque constant Km (N*m/A); assumed 0.45.
    kb : float
        Back-emf constant Kb (V*s/rad); equal to Km in SI units.
    j : float
        Inertia of the motor rotor with the dynamometer rotor J (kg*m^2); assumed 4e-3.
    f : float
        Viscous friction f (N*m*s/rad); assumed 5e-4.
    rated_voltage : float
        Rated armature voltage (V); the default voltage limit.
    rated_torque : float
        The motor's rated torque (N*m); 2.0 N*m (1/2 hp at 1750 rpm).
    rated_load : float
        The dynamometer's 100 % (N*m): the text gives loads as "% of the rated load" of the
        MAGTROL brake. 0.8 N*m is calibrated, not read: with it the nominal controller (5.6)
        loses about 300-370 rpm at 18-22 % in experiment 2 and nearly stops at 30 % in
        experiment 3, as the text reports.
    encoder_counts : int
        Encoder counts per revolution, as decoded by the 24-bit counter; assumed 1024.
    noise_std_rpm : float
        Standard deviation of the Gaussian measurement noise added to the speed (rpm).
    velocity : {'instant', 'count_difference'}
        What :meth:`DcMotor.measure` reports: 'instant', the driver's speed estimate at the
        sampling instant (the speed plus noise, rounded to ``velocity_resolution_rpm``), or
        'count_difference', the encoder counts over the last sample / dt (the DS1102 way; a
        mean over the sample, which adds a V(k-1) term to (5.3) and biases its fit).
    velocity_resolution_rpm : float
        Resolution of the 'instant' speed estimate (rpm); 0: none.
    substeps : int
        Integration (RK4) steps per sample; 0 (default): enough for h = dt / substeps to stay
        at half the electrical time constant La/Ra or below (RK4 is unstable past 2.78 La/Ra).
    dt : float
        Sampling period (s); 0.01 s, the DSP's.
    """

    ra: float = 1.5
    la: float = 2e-4
    km: float = 0.45
    kb: float = 0.45
    j: float = 4e-3
    f: float = 5e-4
    rated_voltage: float = 90.0
    rated_torque: float = 2.0
    rated_load: float = 0.8
    encoder_counts: int = 1024
    noise_std_rpm: float = 2.0
    velocity: str = 'instant'
    velocity_resolution_rpm: float = 0.1
    substeps: int = 0
    dt: float = 0.01

    def __post_init__(self) -> None:
        for name in ('ra', 'la', 'km', 'kb', 'j', 'dt', 'rated_voltage', 'rated_torque',
                     'rated_load'):
            if not getattr(self, name) > 0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)!r}')
        if self.f < 0 or self.noise_std_rpm < 0 or self.velocity_resolution_rpm < 0:
            raise ValueError('f, noise_std_rpm and velocity_resolution_rpm must be >= 0')
        if self.velocity not in VELOCITY_SOURCES:
            raise ValueError(f'velocity must be one of {", ".join(VELOCITY_SOURCES)}, got '
                             f'{self.velocity!r}')
        if self.substeps < 0 or self.encoder_counts < 1:
            raise ValueError('substeps must be >= 0 and encoder_counts >= 1')
        if self.dt / self.integration_substeps > 2.5 * self.la / self.ra:
            raise ValueError(f'substeps {self.substeps}: the RK4 step dt/substeps must stay '
                             f'below 2.5 La/Ra = {2.5 * self.la / self.ra:.3g} s')

    @property
    def integration_substeps(self) -> int:
        """RK4 steps per sample (``substeps``, or the automatic choice for 0)."""
        if self.substeps:
            return self.substeps
        return max(10, math.ceil(self.dt * 2.0 * self.ra / self.la))

    @property
    def dc_gain(self) -> float:
        """Steady-state speed per volt Km / (Ra f + Kb Km) of (5.1) ((rad/s)/V)."""
        return self.km / (self.ra * self.f + self.kb * self.km)

    @property
    def load_gain(self) -> float:
        """Steady-state speed drop per N*m of load Ra / (Ra f + Kb Km) ((rad/s)/(N*m))."""
        return self.ra / (self.ra * self.f + self.kb * self.km)

    def steady_speed(self, voltage: float, torque: float = 0.0) -> float:
        """Analytic steady-state speed (rad/s) at ``voltage`` (V) against ``torque`` (N*m)."""
        return self.dc_gain * voltage - self.load_gain * torque

    @property
    def mechanical_time_constant(self) -> float:
        """tau = J Ra / (Ra f + Kb Km) of (5.1) (s)."""
        return self.j * self.ra / (self.ra * self.f + self.kb * self.km)

    def discrete_model(self, dt: float | None = None) -> tuple:
        """The true (f_linear, g_linear) of (5.3) for w in rpm and V in V: the exact
        zero-order-hold discretization of (5.1), f = exp(-dt / tau), g = K (1 - f) with K the
        DC gain in rpm/V. (The text's forward Euler, 1 - dt / tau, is its approximation.) This
        is what the identification of chapter V should recover."""
        dt = self.dt if dt is None else float(dt)
        f = math.exp(-dt / self.mechanical_time_constant)
        return f, self.dc_gain / RPM * (1.0 - f)


def _rk4_map(a: np.ndarray, b: np.ndarray, h: float, n: int) -> tuple:
    """Exact composition of ``n`` RK4 steps of size ``h`` of x' = A x + B u (u held).

    For a linear system one RK4 step is x+ = P x + Q u with P = I + hA + (hA)^2/2 + (hA)^3/6 +
    (hA)^4/24 and Q = h (I + hA/2 + (hA)^2/6 + (hA)^3/24) B; ``n`` steps are P^n and
    (P^(n-1) + ... + I) Q. Returns (P^n, sum Q) as nested float lists (plain-float arithmetic
    is faster than numpy for 3 x 3).
    """
    ha = h * a
    eye = np.eye(len(a))
    ha2 = ha @ ha
    ha3 = ha2 @ ha
    p = eye + ha + ha2 / 2 + ha3 / 6 + ha3 @ ha / 24
    q = h * (eye + ha / 2 + ha2 / 6 + ha3 / 24) @ b
    pn, qn = eye, np.zeros_like(q)
    for _ in range(n):
        pn, qn = p @ pn, p @ qn + q
    return pn.tolist(), qn.tolist()


class DcMotor:
    """Armature-controlled DC motor with a dynamometer brake, sampled every ``params.dt``.

    The voltage and the brake torque are held over a sample (zero-order hold, as the D/A
    holds); ``substeps`` RK4 steps integrate it. The brake is a dry-friction load: it opposes
    the rotation with ``brake_torque`` and holds the shaft at rest while the motor torque
    is below it (a hysteresis brake at a dial setting). While the speed keeps its sign over a
    sample the RK4 steps are applied as one precomputed map (bit-for-bit the same arithmetic
    up to rounding); otherwise step by step, stopping the shaft when the brake would reverse
    it.

    Parameters
    ----------
    params : DcMotorParams
        Motor constants.
    seed : int or None
        Seed of the measurement noise (``numpy.random.default_rng``).
    v_max : float or None
        Voltage limit (V), symmetric; ``None``: the rated voltage.
    """

    def __init__(self, params: DcMotorParams = DcMotorParams(), *, seed: int | None = 0,
                 v_max: float | None = None) -> None:
        self.params = p = params
        self.v_max = p.rated_voltage if v_max is None else float(v_max)
        if not self.v_max > 0:
            raise ValueError(f'v_max must be > 0, got {v_max!r}')
        self._rng = np.random.default_rng(seed)
        h = p.dt / p.integration_substeps
        # state x = (i [A], w [rad/s], theta [rad]); input u = (V [V], T [N*m], signed)
        a = np.array([[-p.ra / p.la, -p.kb / p.la, 0.0],
                      [p.km / p.j, -p.f / p.j, 0.0],
                      [0.0, 1.0, 0.0]])
        b = np.array([[1.0 / p.la, 0.0], [0.0, -1.0 / p.j], [0.0, 0.0]])
        self._sample = _rk4_map(a, b, h, p.integration_substeps)
        self._sub = _rk4_map(a, b, h, 1)
        # shaft held by the brake: only the armature current moves (w = 0)
        a_held = np.array([[-p.ra / p.la, 0.0, 0.0], [0.0] * 3, [0.0] * 3])
        self._held = _rk4_map(a_held, b * [[1.0, 0.0]], h, 1)
        self._counts_per_rad = p.encoder_counts / (2.0 * math.pi)
        self._noise = p.noise_std_rpm * RPM
        self._instant = p.velocity == 'instant'
        self._resolution = p.velocity_resolution_rpm * RPM
        self.x = [0.0, 0.0, 0.0]
        self.k = 0
        self.voltage = 0.0           # last applied (clamped) voltage (V)
        self.brake_torque = 0.0      # last applied brake torque (N*m)
        self.clamped = 0             # samples whose voltage was clamped
        self._counter = 0            # 24-bit counter value latched at the last sample
        self._delta = 0              # signed count difference over the last sample
        self._counts = 0             # unwrapped counts (the driver's position)

    @property
    def current(self) -> float:
        """Armature current i (A), true."""
        return self.x[0]

    @property
    def speed(self) -> float:
        """Shaft speed w (rad/s), true."""
        return self.x[1]

    @property
    def speed_rpm(self) -> float:
        """Shaft speed (rpm), true."""
        return self.x[1] / RPM

    @property
    def angle(self) -> float:
        """Shaft angle theta (rad), true."""
        return self.x[2]

    @property
    def position(self) -> float:
        """Shaft angle from the encoder (rad): unwrapped counts x 2 pi / counts per rev."""
        return self._counts / self._counts_per_rad

    def step(self, voltage: float, brake_torque: float = 0.0) -> None:
        """Advance one sample of ``dt`` s.

        Parameters
        ----------
        voltage : float
            Armature voltage (V) held over the sample; clamped to +/- ``v_max``.
        brake_torque : float
            Magnitude of the dynamometer's braking torque (N*m, >= 0), held over the sample.

        Raises
        ------
        ValueError
            If the voltage or the torque is not finite (the state would be lost).
        """
        if not (math.isfinite(voltage) and math.isfinite(brake_torque)):
            raise ValueError(f'voltage and brake torque must be finite, got {voltage!r}, '
                             f'{brake_torque!r}')
        v = min(max(float(voltage), -self.v_max), self.v_max)
        if v != voltage:
            self.clamped += 1
        t = max(float(brake_torque), 0.0)
        self.voltage, self.brake_torque = v, t
        x = self.x
        s = math.copysign(1.0, x[1]) if x[1] != 0.0 else 0.0
        if t == 0.0 or s != 0.0:
            new = _apply(self._sample, x, v, s * t)
            if t == 0.0 or new[1] * s > 0.0:
                self._finish(new)
                return
        for _ in range(self.params.integration_substeps):
            x = self._substep(x, v, t)
        self._finish(x)

    def _substep(self, x: list, v: float, t: float) -> list:
        w = x[1]
        if w == 0.0:
            drive = self.params.km * x[0]
            if abs(drive) <= t:          # the brake holds the shaft
                return _apply(self._held, x, v, 0.0)
            s = math.copysign(1.0, drive)
        else:
            s = math.copysign(1.0, w)
        new = _apply(self._sub, x, v, s * t)
        if new[1] * s < 0.0:             # the brake stops the shaft, never reverses it
            new[1] = 0.0
        return new

    def _finish(self, x: list) -> None:
        self.x = x
        self.k += 1
        wrap = 1 << COUNTER_BITS
        counter = math.floor(x[2] * self._counts_per_rad) % wrap
        # decode the wrapping counter as a signed difference, as the DSP does
        self._delta = (counter - self._counter + wrap // 2) % wrap - wrap // 2
        self._counter = counter
        self._counts += self._delta

    def free_speed(self, voltage: float) -> float:
        """The speed (rad/s) one sample on from the present state at ``voltage`` (V, clamped)
        without any brake: what the nominal motor would do. The state is not changed."""
        v = min(max(float(voltage), -self.v_max), self.v_max)
        return _apply(self._sample, self.x, v, 0.0)[1]

    def measure(self) -> float:
        """Measured speed (rad/s) plus Gaussian noise of ``noise_std_rpm``: the speed at the
        sampling instant rounded to ``velocity_resolution_rpm`` ('instant'), or the encoder's
        count difference over the last sample / dt, quantized to 2 pi / (counts per rev x dt)
        ('count_difference')."""
        if self._instant:
            w = self.x[1]
            if self._noise:
                w += self._noise * self._rng.standard_normal()
            if self._resolution:
                w = round(w / self._resolution) * self._resolution
            return w
        w = self._delta / (self._counts_per_rad * self.params.dt)
        if self._noise:
            w += self._noise * self._rng.standard_normal()
        return w

    def run(self, voltages, brake_torques=None) -> np.ndarray:
        """Apply a sequence of voltages (V) and brake torques (N*m); return the measured speeds
        (rad/s) after each sample, as an array."""
        n = len(voltages)
        torques = np.zeros(n) if brake_torques is None else brake_torques
        out = np.empty(n)
        for k in range(n):
            self.step(voltages[k], torques[k])
            out[k] = self.measure()
        return out


def _apply(m: tuple, x: list, v: float, t: float) -> list:
    (p0, p1, p2), (q0, q1, q2) = m
    x0, x1, x2 = x
    return [p0[0] * x0 + p0[1] * x1 + p0[2] * x2 + q0[0] * v + q0[1] * t,
            p1[0] * x0 + p1[1] * x1 + p1[2] * x2 + q1[0] * v + q1[1] * t,
            p2[0] * x0 + p2[1] * x1 + p2[2] * x2 + q2[0] * v + q2[1] * t]


@dataclass(frozen=True)
class BrakeProfile:
    """Load of the dynamometer as a fraction of its rated load (``DcMotorParams.rated_load``),
    over time.

    The text gives only the range of each experiment's load, set "on line" by hand with the
    brake dial during the 5,000-step run. The stand-in chosen here: no load before ``onset``;
    from it a raised cosine ``low + (high - low) (1 - cos(2 pi (t - onset) / period)) / 2``,
    starting at ``low`` (the dial turned abruptly to ``low``), smooth and deterministic.

    Parameters
    ----------
    low, high : float
        Range of the load (fraction of the rated load).
    onset : float
        Time of the first load (s).
    period : float
        Period of the raised cosine (s).
    """

    low: float
    high: float
    onset: float = 5.0
    period: float = 20.0

    def fraction(self, t: float) -> float:
        """Load at time ``t`` (s), as a fraction of the rated load."""
        if t < self.onset:
            return 0.0
        phase = 2.0 * math.pi * (t - self.onset) / self.period
        return self.low + (self.high - self.low) * 0.5 * (1.0 - math.cos(phase))


# Experiments 1-4 (sections 5.1-5.4); onset at step 500 (5 s). Periods: 20 s (peaks at steps
# 1500 and 3500; experiment 4's motor stops about 1300-1700 and 3200-4000), and for experiment 3
# 53.5 s, one hump peaking at step 3175, the middle of its near-stop from step 2500 to 3850.
EXPERIMENTS = {
    1: BrakeProfile(0.15, 0.17),
    2: BrakeProfile(0.18, 0.22),
    3: BrakeProfile(0.18, 0.30, period=53.5),
    4: BrakeProfile(0.15, 0.28),
}


def experiment_load(n: int, k: int, dt: float = 0.01) -> float:
    """Load of experiment ``n`` (1-4; 0: none) at step ``k``, as a fraction of the rated load
    (see :class:`BrakeProfile` and :data:`EXPERIMENTS`); ``dt`` is the sampling period (s)."""
    if n == 0:
        return 0.0
    if n not in EXPERIMENTS:
        raise ValueError(f'experiment must be 0-4, got {n!r}')
    return EXPERIMENTS[n].fraction(k * dt)


def excitation_voltage(k: int, volts_per_unit: float = DSP_VOLTS) -> float:
    """The identification input (5.4) in volts: (0.015 sin(k pi / 2000) + 0.015) x
    ``volts_per_unit``. The text's 0.015 is a DSP D/A value of unknown scale; the default
    2000 V per unit maps its peak 0.03 to 60 V (0-1270 rpm with the default motor), the speed
    range of experiments 1-4."""
    return (0.015 * math.sin(k * math.pi / 2000.0) + 0.015) * volts_per_unit


@dataclass(frozen=True)
class BrakeLoad:
    """One dynamometer load of a scenario: ``profile(k) * fraction(k)`` of the rated load.

    ``fraction`` is an :class:`fda_core.expr.Expression` of k (the dial setting, a fraction of
    ``DcMotorParams.rated_load``); ``profile`` the failure time profile (abrupt U(k - T) or
    incipient) that switches it on.
    """

    name: str
    profile: object
    fraction: object


class MotorPlant:
    """The simulated plant of the chapter V scenarios: the DC motor, its dynamometer loads, and
    the identified nominal model (5.3) as ``model`` (what the regulator inverts).

    Same interface as :class:`fda_plant.plant.SimulatedPlant`: :meth:`step` applies V(k) (V),
    :meth:`measure` gives the speed (rpm). ``last_failure_output`` is the true failure effect
    F(Torque(k)) of (5.7) on the last sample: the loaded speed minus the speed the motor would
    have reached from the same state without the brake (rpm).

    Parameters
    ----------
    model : nominal model with ``n_inputs`` = ``n_outputs`` = 1 (the identified (5.3))
    params : DcMotorParams
        Motor constants; ``noise_std_rpm`` is replaced by ``noise_std``.
    loads : sequence of BrakeLoad
    noise_std : float
        Speed measurement noise (rpm).
    u_limits : (float, float)
        Voltage limits (V).
    seed : int
        Seed of the measurement noise.
    sensor_faults : sequence of :class:`fda_plant.sensors.SensorFault`
        Injected bad speed measurements (the motor itself is not affected).
    """

    def __init__(self, *, model, params: DcMotorParams = DcMotorParams(), loads=(),
                 noise_std: float = 0.0, u_limits=(-90.0, 90.0), seed: int = 0,
                 sensor_faults=()) -> None:
        self.model = model
        self.params = dataclasses.replace(params, noise_std_rpm=float(noise_std))
        self.u_limits = (float(u_limits[0]), float(u_limits[1]))
        # the motor's own clamp stays wider than the scenario's limits, which bind first
        self.motor = DcMotor(self.params, seed=seed,
                             v_max=max(abs(self.u_limits[0]), abs(self.u_limits[1]), 1e-9))
        self.loads = tuple(loads)
        self.sensor_faults = tuple(sensor_faults)
        self.state_clipped = 0
        self.k = 0
        self.brake_fraction = 0.0
        self.last_failure_output = np.zeros(1)
        self.last_active_failures: tuple = ()

    @property
    def y(self):
        """True speed (rpm), shape (1,)."""
        return np.array([self.motor.speed_rpm])

    def measure(self):
        """Measured speed (rpm), shape (1,); what a faulty sensor reports during an injected
        sensor fault (:mod:`fda_plant.sensors`)."""
        return apply_sensor_faults(np.array([self.motor.measure() / RPM]), self.k,
                                   self.sensor_faults)

    def clip(self, u):
        """Voltage limits; a non-finite command is replaced by 0 V before limiting."""
        u = np.asarray(u, dtype=float).reshape(1)
        u = np.where(np.isfinite(u), u, 0.0)
        return np.clip(u, *self.u_limits)

    def load_fraction(self, k: int) -> tuple:
        """(fraction of the rated load, names of the acting loads) at step ``k``."""
        total, active = 0.0, []
        for load in self.loads:
            beta = load.profile(k)
            if beta != 0.0:
                total += beta * load.fraction(k, _no_signals)
                active.append(load.name)
        return max(total, 0.0), tuple(active)

    def step(self, u):
        """Apply V(k) over one sample; return the true speed at k+1 (rpm), shape (1,)."""
        v = float(self.clip(u)[0])
        fraction, active = self.load_fraction(self.k)
        free = self.motor.free_speed(v)
        self.motor.step(v, fraction * self.params.rated_load)
        self.brake_fraction = fraction
        self.last_active_failures = active
        self.last_failure_output = np.array([(self.motor.speed - free) / RPM])
        self.k += 1
        return self.y


def _no_signals(kind, channel, lag):
    raise ExpressionError('a brake load is a function of k only')


STOPPED_RPM = 20.0    # below this the motor counts as stopped ...
MOVING_RPM = 100.0    # ... where the desired speed is above this


def stopped(speed_rpm, desired_rpm):
    """Mask of the samples where the motor stands while it should turn: speed below
    :data:`STOPPED_RPM` with the desired speed above :data:`MOVING_RPM` (chapter V: "the
    rotation actually stops"). Arrays of one shape, rpm."""
    speed = np.asarray(speed_rpm, dtype=float)
    desired = np.asarray(desired_rpm, dtype=float)
    return (np.abs(speed) < STOPPED_RPM) & (desired > MOVING_RPM)
