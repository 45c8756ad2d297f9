"""Off-line identification of the DC motor's nominal model (chapter V, (5.3)-(5.5)).

The excitation (5.4), V(k) = 0.015 sin(k pi / 2000) + 0.015 (D/A units, here times
:data:`fda_plant.motor.DSP_VOLTS` V per unit), is sent for ``steps`` samples through the motor
bridge; the bag of ``plant/output`` and ``regulator/command`` is fitted by batch least squares
(5.5) to the first-order model (5.3), w(k+1) = f_linear w(k) + g_linear V(k) (w in rpm, V in
V), with the bias of the noisy regressor w(k) compensated (see :func:`fit_first_order`: the slow
excitation (5.4) leaves (5.5) alone badly biased by a few rpm of noise), and the detection
threshold is suggested from the nominal residuals: the mean of
|w(k+1) - f w(k) - g V(k)| over a time-shifting window of 5 samples, (3.57) with the square
replaced by the absolute value, as chapter V does.

Usage::

    python -m fda_experiments.identify [--steps 20000] [--rate 100] [--out DIR] [--seed N]
                                   [--noise-rpm X] [--no-driver] [--from-bag BAG]

The run is real time: the text's 20,000 steps at 100 Hz take 200 s. It starts, in one process
and one executor, the simulated motor driver (:mod:`fda_plant.motor_driver_node`), the bridge
(:mod:`fda_plant.bridge_node`), an excitation node that answers every sample k with V(k), and
the recorder. With real hardware, run your ros2_control driver (``joint_states``,
``voltage_controller/commands``) and pass ``--no-driver``: only the bridge, the excitation and
the recorder start. ``--from-bag`` fits an existing bag and runs nothing. The pure functions
(:func:`excitation`, :func:`fit_first_order`, :func:`residual_threshold`,
:func:`write_params`) import no rclpy.
"""
from __future__ import annotations

import argparse
import datetime
import math
import os
import pathlib
import sys
import subprocess

import numpy as np
import yaml
from fda_plant.motor import DSP_VOLTS, excitation_voltage
from fda_bringup.bag import BagReadError, read_bag
from fda_bringup.graph import merge_ros_params, write_params as write_ros_params
from fda_bringup.recorder_node import RecorderNode
from fda_bringup.run import close_nodes, spin_until_recorded
from fda_bringup.summary import run_arrays
from fda_core.errors import FdaError
from fda_core.progress import Progress
from fda_experiments.identify_bridge import windowed_mean
from fda_msgs.msg import ControlCommand, PlantOutput
from fda_plant.bridge_node import BridgeNode
from fda_plant.motor_driver_node import MotorDriverNode
from fda_ros.endpoints import publisher, subscription
from fda_ros.qos import command_qos
from fda_ros.topics import COMMAND, PLANT_OUTPUT
from rclpy.node import Node
import rclpy

WINDOW = 5          # samples of the time-shifting evaluation window (chapter V)
MARGIN = 1.5        # suggested threshold = MARGIN x the largest nominal windowed residual
REJECT_SIGMA = 6.0  # rows beyond this many residual sigmas are left out of the fit
PARAMS_FILE = 'nominal_motor.yaml'
RUN_PARAMS_FILE = 'params.yaml'   # the same model as dotted fields for scripts/run.sh --params
LAW = 'excitation'


def excitation(k: int, *, scale: float = DSP_VOLTS) -> float:
    """The identification input (5.4) at step ``k``, in volts.

    Parameters
    ----------
    k : int
        Step index.
    scale : float
        Volts per D/A unit of the text's 0.015 (V); default 2000 V, so V(k) spans 0-60 V.

    Returns
    -------
    float
        (0.015 sin(k pi / 2000) + 0.015) x ``scale`` (V).
    """
    return excitation_voltage(k, scale)


def fit_first_order(w, v, *, noise_std: float = 0.0) -> tuple:
    """Batch least squares (5.5) of w(k+1) = f w(k) + g V(k), bias-compensated.

    Z = w[1:], H = [w[:-1], v[:-1]], theta = (H'H - n s^2 e1 e1')^-1 H'Z. With ``noise_std``
    s = 0 this is (5.5) itself. White measurement noise of variance s^2 on w(k) inflates the
    (1, 1) entry of H'H by n s^2, and since the excitation (5.4) is so slow that w(k) ~ K V(k)
    nearly everywhere, that alone drags f towards 0 (at 2 rpm of noise f is 8 % low and g 19 %
    high); subtracting it is the bias-compensated least squares estimate (Soderstrom &
    Stoica, System Identification, sec. 7.6), consistent for white noise. Rows with a
    non-finite entry (a missing sample in a recorded run) are left out.

    Parameters
    ----------
    w : array_like, shape (n,)
        Measured speed w(k) (rpm, or any unit: f is dimensionless, g is in w-units per V).
    v : array_like, shape (n,)
        Input V(k) applied over [k, k+1) (V); the last entry is not used.
    noise_std : float
        Standard deviation of the measurement noise on w (w-units, >= 0), e.g. from
        :func:`noise_std_estimate`; 0: plain (5.5).

    Returns
    -------
    (float, float)
        f_linear (dimensionless) and g_linear (w-units per V).

    Raises
    ------
    ValueError
        If the arrays differ in length, fewer than 2 usable rows remain, or ``noise_std`` is
        negative or leaves the corrected normal equations singular.
    """
    w = np.asarray(w, dtype=float)
    v = np.asarray(v, dtype=float)
    if w.shape != v.shape or w.ndim != 1:
        raise ValueError(f'w and v must be 1-D of one length, got {w.shape} and {v.shape}')
    z = w[1:]
    h = np.column_stack([w[:-1], v[:-1]])
    ok = np.isfinite(z) & np.all(np.isfinite(h), axis=1)
    if ok.sum() < 2:
        raise ValueError(f'need at least 2 usable samples, got {int(ok.sum())}')
    if not noise_std >= 0:
        raise ValueError(f'noise_std must be >= 0, got {noise_std!r}')
    h, z = h[ok], z[ok]
    if noise_std == 0:
        theta, *_ = np.linalg.lstsq(h, z, rcond=None)
        return float(theta[0]), float(theta[1])
    normal = h.T @ h
    normal[0, 0] -= len(z) * noise_std ** 2
    if not np.linalg.det(normal) > 0:
        raise ValueError(f'noise_std {noise_std:g} exceeds what the data can hold')
    theta = np.linalg.solve(normal, h.T @ z)
    return float(theta[0]), float(theta[1])


def noise_std_estimate(w, *, order: int = 2) -> float:
    """Standard deviation of white measurement noise on ``w`` (w-units), from its differences
    of ``order``: the second, w(k+1) - 2 w(k) + w(k-1), has variance 6 s^2 for white noise
    (C(2n, n) for the n-th), and a smooth response adds next to nothing; the median absolute
    deviation keeps the rare transient (a voltage step) out. A second-order plant (a
    pendulum: its acceleration jumps with each torque step and is of the noise's size per
    sample) needs ``order`` 3. Non-finite samples are left out."""
    w = np.asarray(w, dtype=float)
    d = np.diff(w, n=order)
    d = d[np.isfinite(d)]
    if len(d) < 10:
        raise ValueError(f'need at least {10 + order} samples to estimate the noise, got '
                         f'{len(w)}')
    mad = float(np.median(np.abs(d - np.median(d))))
    return 1.4826 * mad / math.sqrt(math.comb(2 * order, order))


def fit_first_order_trimmed(w, v, *, noise_std: float, reject_sigma: float = REJECT_SIGMA,
                            max_iter: int = 20) -> tuple:
    """:func:`fit_first_order`, refitted without the rows the fit cannot explain.

    A row whose input was not the one recorded (a command that reached the driver just after
    its sample although the bridge had it in time: the two messages crossed) leaves a residual
    of g x the voltage difference. After the start from rest that is tens of rpm, against
    sqrt(1 + f^2) s of noise, and it is the start that tells f from g (the slow excitation
    (5.4) barely does): one such row costs g a third of its value. Each pass fits the rows
    kept, then keeps every row of the record whose residual is within ``reject_sigma`` x
    sqrt(1 + f^2) s of that fit (so a good row dropped by a bad first fit comes back), until
    the set no longer changes.

    Parameters
    ----------
    w, v : array_like, shape (n,)
        As for :func:`fit_first_order`.
    noise_std : float
        Standard deviation s of the noise on w (w-units, > 0), e.g. from
        :func:`noise_std_estimate`.
    reject_sigma : float
        Rows beyond this many residual standard deviations are left out (> 0).
    max_iter : int
        Passes at most (>= 1).

    Returns
    -------
    (float, float, numpy.ndarray)
        f_linear, g_linear and the indices k of the rows (w(k+1), w(k), V(k)) left out.
    """
    if not (noise_std > 0 and reject_sigma > 0 and max_iter >= 1):
        raise ValueError(f'need noise_std > 0, reject_sigma > 0 and max_iter >= 1, got '
                         f'{noise_std!r}, {reject_sigma!r}, {max_iter!r}')
    w = np.asarray(w, dtype=float)
    v = np.asarray(v, dtype=float)
    usable = np.isfinite(w[1:]) & np.isfinite(w[:-1]) & np.isfinite(v[:-1])
    kept = usable.copy()
    for _ in range(max_iter):
        trimmed = v.copy()
        trimmed[:-1][~kept] = math.nan
        f, g = fit_first_order(w, trimmed, noise_std=noise_std)
        with np.errstate(invalid='ignore'):
            r = np.abs(w[1:] - f * w[:-1] - g * v[:-1])
            now = usable & (r <= reject_sigma * math.sqrt(1.0 + f * f) * noise_std)
        if np.array_equal(now, kept):
            break
        kept = now
    return f, g, np.flatnonzero(usable & ~kept)


def residual_threshold(w, v, f: float, g: float, *, window: int = WINDOW,
                       margin: float = MARGIN, skip: int = 0) -> dict:
    """Nominal residual figures and the suggested detection threshold.

    The residual is e(k) = |w(k+1) - f w(k) - g V(k)|; the detection index is its mean over
    the last ``window`` samples ((3.57) with the absolute value instead of the square, as in
    chapter V). The suggested threshold is ``margin`` x the index's maximum over the record.

    Parameters
    ----------
    w, v : array_like, shape (n,)
        Speed w(k) (rpm) and input V(k) (V), as for :func:`fit_first_order`.
    f, g : float
        Fitted f_linear (dimensionless) and g_linear (rpm/V).
    window : int
        Samples of the evaluation window.
    margin : float
        Factor over the largest windowed residual (> 0).
    skip : int
        Leading residuals left out: the start-up transient (the bridge slew-limits the first
        command) is not the nominal behaviour the threshold is for.

    Returns
    -------
    dict
        ``residual_mean``, ``residual_max`` and ``residual_rms`` of e (rpm); ``windowed_mean``
        and ``windowed_max`` of the index (rpm); ``threshold`` = margin x windowed_max (rpm);
        ``window``, ``margin`` and ``samples`` (residuals used).
    """
    if window < 1 or not margin > 0:
        raise ValueError(f'need window >= 1 and margin > 0, got {window!r}, {margin!r}')
    w = np.asarray(w, dtype=float)
    v = np.asarray(v, dtype=float)
    e = np.abs(w[1:] - f * w[:-1] - g * v[:-1])[max(0, int(skip)):]
    e = e[np.isfinite(e)]
    if len(e) < window:
        raise ValueError(f'need at least {window} residuals, got {len(e)}')
    index = windowed_mean(e, window)
    peak = float(index.max())
    return {'residual_mean': float(e.mean()), 'residual_max': float(e.max()),
            'residual_rms': float(np.sqrt(np.mean(e ** 2))),
            'windowed_mean': float(index.mean()), 'windowed_max': peak,
            'threshold': margin * peak, 'window': int(window), 'margin': float(margin),
            'samples': int(len(e)), 'skipped': max(0, int(skip))}


def dc_gain(f: float, g: float) -> float:
    """Steady-state gain g / (1 - f) of (5.3) (w-units per V; rpm/V for w in rpm)."""
    return g / (1.0 - f) if f != 1.0 else math.inf


def write_params(path, *, f: float, g: float, dt: float, residuals: dict,
                 provenance: dict, check: dict | None = None) -> pathlib.Path:
    """Write the nominal model params file (YAML).

    Parameters
    ----------
    path : str or path
        File to write.
    f, g : float
        f_linear (dimensionless) and g_linear (rpm/V).
    dt : float
        Sampling period (s).
    residuals : dict
        Result of :func:`residual_threshold`.
    provenance : dict
        Where the numbers come from (samples, excitation, bag, date, ...).
    check : dict or None
        Result of :func:`run_nominal_check`: the tracking threshold (``tracking_detection``).

    Returns
    -------
    pathlib.Path
        The file written.
    """
    path = pathlib.Path(path)
    doc = {
        'model': 'w(k+1) = f_linear w(k) + g_linear V(k)  (5.3); w in rpm, V in V',
        'f_linear': float(f),
        'g_linear': float(g),
        'dt': float(dt),
        'dc_gain_rpm_per_v': float(dc_gain(f, g)),
        'detection': {
            'threshold': float(residuals['threshold']),
            'window': residuals['window'],
            'criterion': 'mean of |w(k+1) - f w(k) - g V(k)| over the window ((3.57) with '
                         'the absolute value, chapter V)',
            'margin': residuals['margin'],
        },
        'residuals_rpm': {k: residuals[k] for k in ('residual_mean', 'residual_max',
                                                    'residual_rms', 'windowed_mean',
                                                    'windowed_max', 'samples')},
        'provenance': dict(provenance),
    }
    if check is not None:
        doc['tracking_detection'] = {
            'threshold': float(check['threshold']), 'window': check['window'],
            'criterion': 'mean of |w_d(k) - w(k)| over the window under the nominal controller '
                         '(5.6), fault-free ((3.57) with the absolute value, chapter V)',
            'margin': check['margin'], 'windowed_max': check['windowed_max'],
            'samples': check['samples'], 'run': check['run']}
    path.write_text('# Nominal DC motor model, identified by python -m fda_experiments.identify\n'
                    + yaml.safe_dump(doc, sort_keys=False))
    return path


def write_run_params(path, *, f: float, g: float, dt: float,
                     threshold: float | None = None) -> pathlib.Path:
    """The identified model as a ``scripts/run.sh --params`` file: the dc_motor plant's
    ``plant.params.f_linear``, ``g_linear`` and ``dt``, and with ``threshold`` (rpm, from the
    nominal check) ``detector.threshold``."""
    path = pathlib.Path(path)
    doc = {'plant.params.f_linear': float(f), 'plant.params.g_linear': float(g),
           'plant.params.dt': float(dt)}
    if threshold is not None:
        doc['detector.threshold'] = float(threshold)
    path.write_text('# Identified (5.3), for scripts/run.sh --scenario s5_* --params FILE\n'
                    + yaml.safe_dump(doc, sort_keys=False))
    return path


# -- the bag -----------------------------------------------------------------------------------
def bag_arrays(bag) -> tuple:
    """The identification record of a bag: (w, v, dt).

    ``w[i]`` is y[0] of ``plant/output`` at its i-th step (rpm); ``v[i]`` the voltage applied
    over [k_i, k_i + 1) (V), the next sample's ``u_applied`` (NaN where that sample is
    missing, for the last one, and where the command for k_i came late: the next sample's
    ``command_step`` is not k_i, so the driver may have held another voltage over the
    sample); ``dt`` the sampling period (s).

    Raises
    ------
    fda_bringup.bag.BagReadError
        If the bag cannot be read or holds no plant output.
    """
    path = pathlib.Path(bag)
    if (path / 'bag').is_dir():
        path = path / 'bag'
    try:
        topics = read_bag(path)
    except Exception as err:  # noqa: BLE001 - any rosbags failure is one error line
        raise BagReadError(f'{path}: not a readable bag ({type(err).__name__}: {err})') from err
    outputs = {}
    for _, msg in topics.get('plant/output', []):
        if len(msg.y) and len(msg.u_applied):
            outputs[int(msg.step)] = (float(msg.y[0]), float(msg.u_applied[0]), float(msg.dt),
                                      int(msg.command_step))
    if len(outputs) < WINDOW + 2:
        raise BagReadError(f'{path}: {len(outputs)} plant/output samples, too few to fit')
    steps = sorted(outputs)
    w = np.array([outputs[k][0] for k in steps])
    v = np.array([outputs[k + 1][1] if k + 1 in outputs and outputs[k + 1][3] == k
                  else math.nan for k in steps])
    return w, v, outputs[steps[0]][2]


def identify_bag(bag, *, margin: float = MARGIN, provenance: dict | None = None) -> dict:
    """Fit a bag: f, g, dc gain, residual figures and the provenance (see :func:`bag_arrays`)."""
    w, v, dt = bag_arrays(bag)
    f_ls, g_ls = fit_first_order(w, v)
    noise = noise_std_estimate(w)
    if noise > 0:
        f, g, rejected = fit_first_order_trimmed(w, v, noise_std=noise)
    else:                      # noise-free: no scale to judge rows by
        (f, g), rejected = fit_first_order(w, v), np.array([], dtype=int)
    # the first second (at least 10 samples) is the start-up transient, not the nominal noise
    skip = min(max(10, int(round(1.0 / dt))) if dt > 0 else 10, max(0, len(w) - 2 * WINDOW))
    res = residual_threshold(w, v, f, g, margin=margin, skip=skip)
    prov = {'bag': str(pathlib.Path(bag).resolve()), 'samples': int(len(w)),
            'excitation': 'V(k) = (0.015 sin(k pi/2000) + 0.015) x volts_per_unit (5.4)',
            'fit': 'batch least squares (5.5), Z = w[1:], H = [w[:-1], V[:-1]], '
                   'bias-compensated for the noise on w(k), refitted without the rows '
                   'beyond reject_sigma residual sigmas',
            'noise_std_estimate_rpm': noise,
            'rows_without_their_command': int(np.count_nonzero(~np.isfinite(v[:-1]))),
            'rows_rejected': [int(k) for k in rejected[:50]],
            'rows_rejected_count': int(len(rejected)),
            'reject_sigma': REJECT_SIGMA,
            'least_squares': {'f_linear': f_ls, 'g_linear': g_ls},
            'date': datetime.datetime.now().isoformat(timespec='seconds')}
    prov.update(provenance or {})
    return {'f': f, 'g': g, 'dt': dt, 'dc_gain': dc_gain(f, g), 'residuals': res,
            'provenance': prov}


# -- the ROS run -------------------------------------------------------------------------------
def excitation_node(signal, *, on_step=None):
    """The node answering the bridge: every ``plant/output`` sample k gets a ControlCommand of
    u = ``signal(k)`` (a list, one value per input); ``on_step(k)`` after each answer (the
    progress)."""

    class ExcitationNode(Node):
        """Answers every plant/output sample k with a ControlCommand of signal(k)."""

        def __init__(self) -> None:
            super().__init__('excitation', start_parameter_services=False)
            self.pub = publisher(self, ControlCommand, COMMAND, command_qos())
            self.sub = subscription(self, PlantOutput, PLANT_OUTPUT, self.on_output)
            self.last_step = -1
            self._msg = ControlCommand(source=ControlCommand.NOMINAL, law=LAW)

        def on_output(self, out: PlantOutput) -> None:
            msg = self._msg
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.step = out.step
            msg.u = signal(int(out.step))
            self.pub.publish(msg)
            self.last_step = max(self.last_step, int(out.step))
            if on_step is not None:
                on_step(self.last_step)

    return ExcitationNode()


def excitation_bag(out_dir) -> pathlib.Path:
    """``out_dir/bag``, the folder created; raises FdaError if the bag exists already."""
    out = pathlib.Path(out_dir)
    bag = out / 'bag'
    if bag.exists():
        raise FdaError(f'{bag} exists already: choose another --out')
    out.mkdir(parents=True, exist_ok=True)
    return bag


def record_excitation_run(nodes_factory, *, bag: pathlib.Path, params: dict, steps: int,
                          timeout: float) -> pathlib.Path:
    """Spin the nodes of an excitation run in this process until the recorder has written
    ``steps`` steps of ``plant/output`` and ``regulator/command`` to ``bag``
    (:func:`excitation_bag`); returns it. ``params`` (node -> ros__parameters, the recorder's
    added) go to ``identify_params.yaml`` beside the bag; ``nodes_factory(on_step)`` makes
    every node but the recorder once rclpy is up (``on_step``: the progress)."""
    params = {**params, 'recorder': {'ros__parameters': {
        'bag': str(bag.resolve()), 'steps': int(steps),
        'topics': ['plant/output', 'regulator/command']}}}
    params_file = bag.parent / 'identify_params.yaml'
    write_ros_params(params_file, params)
    rclpy.init(args=['--ros-args', '--params-file', str(params_file)])
    nodes = []
    progress = Progress(steps, desc='identify', unit='step')
    try:
        recorder = RecorderNode()
        nodes.append(recorder)
        nodes += nodes_factory(progress.set)
        if not spin_until_recorded(nodes, recorder, timeout):
            progress.style = 'off'   # no closing "done" line for a run that timed out
            raise FdaError(f'identification run timed out after {timeout:.0f} s; '
                           f'missing: {recorder.completion.missing()}')
    finally:
        progress.close()
        close_nodes(nodes)
        rclpy.try_shutdown()
    return bag


def run_identification(out_dir, *, steps: int = 20000, rate: float = 100.0, seed: int = 0,
                       noise_std_rpm: float | None = None, driver: bool = True,
                       scale: float = DSP_VOLTS, timeout: float | None = None,
                       ros_params=None) -> pathlib.Path:
    """Excite the motor through the bridge for ``steps`` samples and record ``out_dir/bag``.

    One process, one executor (:func:`fda_ros.executor.make_executor`): the motor driver
    (unless ``driver`` is false: the real driver runs elsewhere), the bridge, the excitation
    node and the recorder (``plant/output``, ``regulator/command``).

    Parameters
    ----------
    out_dir : str or path
        Folder of the run; ``bag`` must not exist in it.
    steps : int
        Samples to record (the run stops after step ``steps``).
    rate : float
        Sampling rate of the driver and the bridge (Hz).
    seed : int
        Seed of the simulated measurement noise.
    noise_std_rpm : float or None
        Standard deviation of the simulated noise (rpm); ``None``: the driver's default.
    driver : bool
        Start the simulated motor driver.
    scale : float
        Volts per D/A unit of (5.4) (V).
    timeout : float or None
        Give up after this many seconds (s); default 30 s + 3 x the run's nominal length.
    ros_params : str or path or None
        A ROS params YAML merged over the generated ``identify_params.yaml`` (e.g. the bridge's
        joint, topics and voltage limits for a real driver).

    Returns
    -------
    pathlib.Path
        The bag folder.
    """
    bag = excitation_bag(out_dir)
    period = 1.0 / rate
    # a loaded host pauses tens of ms at times: the stale alarm stays well above that
    stale = max(5, math.ceil(0.3 * rate))
    params = {
        # the excitation node commands the bridge (it accepts only its command_publisher)
        'motor_bridge': {'ros__parameters': {'period': period, 'stale_periods': stale,
                                             'command_publisher': 'excitation'}},
        'motor_driver': {'ros__parameters': {'rate': float(rate), 'seed': int(seed)}}}
    if noise_std_rpm is not None:
        params['motor_driver']['ros__parameters']['noise_std_rpm'] = float(noise_std_rpm)
    if ros_params:
        params = merge_ros_params(params, ros_params)

    def nodes(on_step):
        return [excitation_node(lambda k: [excitation(k, scale=scale)], on_step=on_step),
                BridgeNode()] + ([MotorDriverNode()] if driver else [])
    return record_excitation_run(nodes, bag=bag, params=params, steps=steps,
                                 timeout=timeout or 30.0 + 3.0 * steps * period)


CHECK_SCENARIO = 's5_0_nominal_check'


def tracking_threshold(y, y_desired, *, window: int = WINDOW, margin: float = MARGIN,
                       skip: int = 0) -> dict:
    """The detection threshold of (3.57) with the absolute value, from a fault-free run under
    the nominal controller: ``margin`` x the largest mean of |w_d(k) - w(k)| over a
    time-shifting ``window`` (chapter V's "tested using this criterion with the presence of
    measurement noises"). Arrays in rpm, shape (n,); ``skip`` leading samples left out."""
    e = np.abs(np.asarray(y_desired, dtype=float) - np.asarray(y, dtype=float))[skip:]
    e = e[np.isfinite(e)]
    if len(e) < window:
        raise ValueError(f'need at least {window} tracking errors, got {len(e)}')
    index = windowed_mean(e, window)
    peak = float(index.max())
    return {'tracking_mean': float(e.mean()), 'windowed_max': peak,
            'threshold': margin * peak, 'window': int(window), 'margin': float(margin),
            'samples': int(len(e)), 'skipped': int(skip)}


def run_nominal_check(out_dir, run_params, *, steps: int, driver: bool = True,
                      noise_std_rpm: float | None = None, seed: int = 0,
                      margin: float = MARGIN, ros_params=None) -> dict:
    """The last off-line step of chapter V: the nominal controller (5.6) with the identified
    model on the fault-free motor, through the bridge (``run.sh --hardware``: with ``driver``
    the simulated one, else the user's), for ``steps`` samples in real time. Returns
    :func:`tracking_threshold` of the run, with ``run`` its folder."""

    out = pathlib.Path(out_dir)
    params = yaml.safe_load(pathlib.Path(run_params).read_text())
    params['seed'] = int(seed)
    params['period'] = float(params.get('plant.params.dt', 0.01))   # the identified rate
    if noise_std_rpm is not None:
        params['noise.std'] = float(noise_std_rpm)
    check_params = out.parent / f'{out.name}-params.yaml'
    check_params.write_text(yaml.safe_dump(params, sort_keys=False))
    cmd = [sys.executable, '-m', 'fda_bringup.run', '--scenario', CHECK_SCENARIO, '--hardware',
           '--params', str(check_params), '--steps', str(int(steps)), '--out', str(out)]
    if not driver:
        cmd.append('--no-driver')
    if ros_params:
        cmd += ['--ros-params', str(ros_params)]
    # a child process: a fresh rclpy context after the identification's
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = ' '.join(proc.stderr.strip().splitlines()[-2:])
        raise FdaError(f'the nominal check run failed (exit {proc.returncode}): {tail}')
    arrays = run_arrays(out / 'bag')
    dt = float(params.get('plant.params.dt', 0.01))
    skip = max(10, int(round(1.0 / dt)))   # the first second: start-up, as for the residuals
    result = tracking_threshold(arrays['y'][:, 0], arrays['y_desired'][:, 0], margin=margin,
                                skip=skip)
    result['run'] = str(out)
    return result


def report(result: dict, params_file) -> str:
    """Human-readable figures of an identification."""
    r = result['residuals']
    return '\n'.join([
        f'[identify] f_linear = {result["f"]:.6f}, g_linear = {result["g"]:.6f} rpm/V '
        f'(dt {result["dt"]:g} s, {result["provenance"]["samples"]} samples)',
        f'[identify] noise on w estimated '
        f'{result["provenance"]["noise_std_estimate_rpm"]:.3f} rpm; '
        f'plain (5.5) without its compensation: f_linear = '
        f'{result["provenance"]["least_squares"]["f_linear"]:.6f}, g_linear = '
        f'{result["provenance"]["least_squares"]["g_linear"]:.6f}',
        f'[identify] rows left out: {result["provenance"]["rows_without_their_command"]} '
        f'whose command came late, {result["provenance"]["rows_rejected_count"]} beyond '
        f'{result["provenance"]["reject_sigma"]:g} sigma of the fit '
        f'(steps {result["provenance"]["rows_rejected"][:10]})',
        f'[identify] DC gain g/(1-f) = {result["dc_gain"]:.3f} rpm/V',
        f'[identify] nominal residual |w(k+1) - f w(k) - g V(k)|: mean {r["residual_mean"]:.3f}'
        f', rms {r["residual_rms"]:.3f}, max {r["residual_max"]:.3f} rpm',
        f'[identify] window-{r["window"]} mean of the absolute residual ((3.57) with the '
        f'absolute value, chapter V): mean {r["windowed_mean"]:.3f}, max '
        f'{r["windowed_max"]:.3f} rpm',
        f'[identify] threshold on the model residual = {r["margin"]:g} x max = '
        f'{r["threshold"]:.3f} rpm'] + _check_lines(result.get('nominal_check')) + [
        f'[identify] wrote {params_file}'])


def _check_lines(check) -> list:
    if not check:
        return ['[identify] no nominal check run (--check-steps 0 or --from-bag): the threshold '
                'of the tracking criterion (3.57) is not suggested']
    return [f'[identify] nominal check ({check["samples"] + check["skipped"]} samples under '
            f'(5.6), {check["run"]}): window-{check["window"]} mean |w_d - w| max '
            f'{check["windowed_max"]:.3f} rpm',
            f'[identify] suggested detection threshold ((3.57) with |.|, the scenarios\' '
            f'detector) = {check["margin"]:g} x max = {check["threshold"]:.3f} rpm (text: 100)']


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog='identify.sh', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--steps', type=int, default=20000,
                    help='samples of the excitation (default: %(default)s, the text\'s)')
    ap.add_argument('--rate', type=float, default=100.0,
                    help='sampling rate (Hz) (default: %(default)s, the DSP\'s)')
    ap.add_argument('--out', default=None,
                    help='run folder (default: runs/identify-<time>; with --from-bag: the '
                    'folder of the bag)')
    ap.add_argument('--seed', type=int, default=0, help='seed of the simulated noise')
    ap.add_argument('--noise-rpm', type=float, default=None,
                    help='simulated measurement noise (rpm; default: the driver\'s)')
    ap.add_argument('--margin', type=float, default=MARGIN,
                    help='threshold = margin x max windowed residual (default: %(default)s)')
    ap.add_argument('--no-driver', action='store_true',
                    help='do not start the simulated motor driver (real hardware: the bridge '
                    'talks to your driver on joint_states / voltage_controller/commands)')
    ap.add_argument('--from-bag', default=None, metavar='BAG',
                    help='fit an existing bag (run or bag folder); runs nothing')
    ap.add_argument('--ros-params', default=None, metavar='FILE',
                    help='ROS params YAML merged over the generated one (e.g. motor_bridge: '
                    'joint, joint_states_topic, command_topic, v_min, v_max for your driver); '
                    'the nominal check gets it too')
    ap.add_argument('--check-steps', type=int, default=3000,
                    help='samples of the nominal check after the fit (scenario '
                    f'{CHECK_SCENARIO}: (5.6) on the fault-free motor, which suggests the '
                    'tracking threshold); 0: none (default: %(default)s)')
    return ap.parse_args(argv)


def main(argv=None) -> int:

    args = parse_args(argv)
    try:
        if args.steps < WINDOW + 2 or not args.rate > 0:
            raise FdaError(f'need --steps >= {WINDOW + 2} and --rate > 0')
        if args.from_bag:
            bag = pathlib.Path(args.from_bag)
            out = pathlib.Path(args.out) if args.out else (
                bag if (bag / 'bag').is_dir() else bag.parent)
            prov = {'source': 'existing bag (--from-bag)'}
        else:
            stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
            root = pathlib.Path(os.environ.get('FDA_ROOT', '.'))
            out = pathlib.Path(args.out) if args.out else root / 'runs' / f'identify-{stamp}'
            print(f'[identify] {args.steps} steps at {args.rate:g} Hz '
                  f'({args.steps / args.rate:.0f} s real time) -> {out}', flush=True)
            bag = run_identification(out, steps=args.steps, rate=args.rate, seed=args.seed,
                                     noise_std_rpm=args.noise_rpm, driver=not args.no_driver,
                                     ros_params=args.ros_params)
            prov = {'source': 'simulated motor driver' if not args.no_driver
                    else 'external driver (--no-driver)', 'steps': args.steps,
                    'rate_hz': args.rate, 'seed': args.seed, 'noise_std_rpm': args.noise_rpm,
                    'volts_per_unit': DSP_VOLTS}
        result = identify_bag(bag, margin=args.margin, provenance=prov)
        out.mkdir(parents=True, exist_ok=True)
        run_params = write_run_params(out / RUN_PARAMS_FILE, f=result['f'], g=result['g'],
                                      dt=result['dt'])
        check = None
        if not args.from_bag and args.check_steps > 0:
            print(f'[identify] nominal check: {args.check_steps} steps under (5.6) with the '
                  f'identified model ({args.check_steps / args.rate:.0f} s real time)',
                  flush=True)
            check = run_nominal_check(out / 'nominal_check', run_params,
                                      steps=args.check_steps, driver=not args.no_driver,
                                      noise_std_rpm=args.noise_rpm, seed=args.seed,
                                      margin=args.margin, ros_params=args.ros_params)
            result['nominal_check'] = check
            write_run_params(run_params, f=result['f'], g=result['g'], dt=result['dt'],
                             threshold=check['threshold'])
        params = write_params(out / PARAMS_FILE, f=result['f'], g=result['g'],
                              dt=result['dt'], residuals=result['residuals'],
                              provenance=result['provenance'], check=check)
    except (FdaError, BagReadError, ValueError, OSError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    print(report(result, params), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
