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
motor), not values from the text. No rclpy here: the driver node is a thin wrapper.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RPM = 2.0 * math.pi / 60.0   # rad/s per rpm
COUNTER_BITS = 24            # DS1102 encoder interface counter
DSP_VOLTS = 2000.0           # V per D/A unit of the excitation (5.4): its peak 0.03 -> 60 V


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
        Armature inductance La (H); assumed 5e-3.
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
        Rated load torque (N*m), the 100 % of the brake's "% of the rated load"; 2.0 N*m, the
        motor's rated torque (1/2 hp at 1750 rpm).
    encoder_counts : int
        Encoder counts per revolution, as decoded by the 24-bit counter; assumed 1024.
    noise_std_rpm : float
        Standard deviation of the Gaussian measurement noise added to the speed (rpm).
    substeps : int
        Integration (RK4) steps per sample.
    dt : float
        Sampling period (s); 0.01 s, the DSP's.
    """

    ra: float = 1.5
    la: float = 5e-3
    km: float = 0.45
    kb: float = 0.45
    j: float = 4e-3
    f: float = 5e-4
    rated_voltage: float = 90.0
    rated_torque: float = 2.0
    encoder_counts: int = 1024
    noise_std_rpm: float = 5.0
    substeps: int = 10
    dt: float = 0.01

    def __post_init__(self) -> None:
        for name in ('ra', 'la', 'km', 'kb', 'j', 'dt', 'rated_voltage', 'rated_torque'):
            if not getattr(self, name) > 0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)!r}')
        if self.f < 0 or self.noise_std_rpm < 0:
            raise ValueError('f and noise_std_rpm must be >= 0')
        if self.substeps < 1 or self.encoder_counts < 1:
            raise ValueError('substeps and encoder_counts must be >= 1')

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
        h = p.dt / p.substeps
        # state x = (i [A], w [rad/s], theta [rad]); input u = (V [V], T [N*m], signed)
        a = np.array([[-p.ra / p.la, -p.kb / p.la, 0.0],
                      [p.km / p.j, -p.f / p.j, 0.0],
                      [0.0, 1.0, 0.0]])
        b = np.array([[1.0 / p.la, 0.0], [0.0, -1.0 / p.j], [0.0, 0.0]])
        self._sample = _rk4_map(a, b, h, p.substeps)
        self._sub = _rk4_map(a, b, h, 1)
        # shaft held by the brake: only the armature current moves (w = 0)
        a_held = np.array([[-p.ra / p.la, 0.0, 0.0], [0.0] * 3, [0.0] * 3])
        self._held = _rk4_map(a_held, b * [[1.0, 0.0]], h, 1)
        self._counts_per_rad = p.encoder_counts / (2.0 * math.pi)
        self._noise = p.noise_std_rpm * RPM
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
        for _ in range(self.params.substeps):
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

    def measure(self) -> float:
        """Measured speed (rad/s): the encoder's count difference over the last sample / dt
        (quantized to 2 pi / (counts per rev x dt)) plus Gaussian noise of ``noise_std_rpm``."""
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
    """Load of the dynamometer as a fraction of the rated torque, over time.

    The text gives only the range of each experiment's load, set "on line" by hand with the
    brake dial during the 5,000-step run. The stand-in chosen here: no load before ``onset``;
    from it a raised cosine ``low + (high - low) (1 - cos(2 pi (t - onset) / period)) / 2``,
    starting at ``low`` (the dial turned abruptly to ``low``), smooth and deterministic.

    Parameters
    ----------
    low, high : float
        Range of the load (fraction of the rated torque).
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
        """Load at time ``t`` (s), as a fraction of the rated torque."""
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
    """Load of experiment ``n`` (1-4; 0: none) at step ``k``, as a fraction of the rated
    torque (see :class:`BrakeProfile` and :data:`EXPERIMENTS`); ``dt`` is the sampling period
    (s)."""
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
