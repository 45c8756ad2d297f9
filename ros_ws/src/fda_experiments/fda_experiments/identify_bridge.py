"""Identification of any bridged plant: excite it, record the bag, fit a nominal model
(issue 19, points 2 and 3).

The text's cases 3 and 4 start from a plant nobody modelled: a nominal model is identified
off-line, then detection, diagnosis and accommodation run on top of it. This is that first
step for a plant behind ros2_control topics, configured by a bridge params file
(``config/bridges/pendulum.yaml`` is the worked example):

1. ``--excite``: the generic bridge (:mod:`fda_plant.bridge_node`) drives the plant with the
   bounded excitation of the file's ``excitation`` block (PRBS or multisine,
   :mod:`fda_experiments.excitation`, within the input's limits), one command answering each
   sample k, and the recorder writes ``plant/output`` and ``regulator/command`` to
   ``<out>/bag``. Real time, one process; ``--driver pendulum`` starts the simulated pendulum
   in front of the bridge, none (the default) talks to your driver.
2. ``--model arx`` (on the bag just recorded, or ``--from-bag RUN ...``): y(k+1) = a1 y(k) +
   ... + b u(k) + c by least squares (:mod:`fda_experiments.arx`), the output lags chosen by
   the free-run error on the held-out last 30 % of each record, the bias of the measurement
   noise compensated. Written to ``<out>/nominal_model.yaml`` (the ``plant`` block of an
   ``arx`` scenario), ``<out>/params.yaml`` (the same as dotted fields for
   ``scripts/run.sh --params``, with the suggested ``detector.threshold``),
   ``<out>/identification.md`` and ``<out>/plots/*.png`` (one-step and free-run predictions on
   the held-out data).
3. ``--model nn``: the same lags, then the (4.12) MLP and its NN nominal controller (§4.3.1)
   (:mod:`fda_experiments.identify_nn`) as versioned model files; ``params.yaml`` sets
   ``regulator.nominal: nn`` with both over the ARX plant block, which sizes the graph.

The detection threshold is suggested from the nominal residuals as §5.2 and chapter VI do: the
mean of |y(k+1) - N(y(k), ..., u(k))| over a time-shifting window (the detector
``residual_abs``, (6.1) with the absolute value), times a margin, over the whole record.

The fit, the figures and the report import no rclpy; the ROS run is :func:`record_excitation`.
"""
from __future__ import annotations

import argparse
import datetime
import math
import os
import pathlib
import sys

import numpy as np
import yaml
from fda_core.config import Fields, load_params_yaml
from fda_core.errors import FdaError
from fda_core.models import ARX_MAX_LAGS

from .arx import ArxModel, fit_arx, held, smallest_within, validation_errors
from .excitation import KINDS, ExcitationSpec, excitation

WINDOW = 5           # samples of the residual's time-shifting window (chapter V, (3.57))
MARGIN = 1.5         # suggested threshold = MARGIN x the largest windowed nominal residual
SPLIT = 0.7          # the first 70 % of each record fits, the rest validates
MODEL_FILE = 'nominal_model.yaml'
RUN_PARAMS_FILE = 'params.yaml'
REPORT_FILE = 'identification.md'
EXCITATION_DEFAULTS = {'kind': 'prbs', 'mean': 0.0, 'amplitude': None, 'hold': 5, 'order': 9,
                       'f_min': 0.1, 'f_max': 5.0, 'seed': 1}
LAW = 'excitation'


# -- the excitation of a bridge file ---------------------------------------------------------
def excitation_spec(bridge_file) -> ExcitationSpec:
    """The ``excitation`` block of the bridge params file ``bridge_file``, for its first input
    channel: its limits and the file's period bound it.

    Raises
    ------
    fda_core.errors.ScenarioError
        Naming the file and the field: no excitation block, an unknown field, a bad value, an
        amplitude that leaves the input's limits.
    """
    from fda_plant.bridge_channels import read_bridge_file
    path = str(bridge_file)
    bridge = read_bridge_file(path)
    f = Fields(path)
    content = load_params_yaml(path, if_empty='empty bridge params file')
    if content.get('excitation') is None:
        raise f.error('excitation', 'missing: what --excite sends (kind, mean, amplitude, '
                      'hold or f_min/f_max)')
    block = f.mapping(content['excitation'], 'excitation', EXCITATION_DEFAULTS)
    if block['amplitude'] is None:
        raise f.error('excitation.amplitude', 'required (input units)')
    values = {'kind': f.choice(block['kind'], 'excitation.kind', KINDS),
              **{k: f.number(block[k], f'excitation.{k}')
                 for k in ('mean', 'amplitude', 'f_min', 'f_max')},
              **{k: f.integer(block[k], f'excitation.{k}', low=0 if k == 'seed' else 1)
                 for k in ('hold', 'order', 'seed')}}
    try:
        return ExcitationSpec(limits=tuple(bridge.config.inputs[0].limits),
                              period=bridge.config.period, **values)
    except ValueError as err:          # 'field: reason', the field first
        name, _, reason = str(err).partition(': ')
        raise f.error(f'excitation.{name}', reason) from err


# -- the record ------------------------------------------------------------------------------
def read_records(bags) -> tuple:
    """The identification records of ``bags`` (run or bag folders): a list of (y, u) pairs and
    the sampling period.

    ``y[i]`` is y[0] of ``plant/output`` at its i-th step; ``u[i]`` the input applied over
    [k_i, k_i + 1) (NaN where the next sample is missing or its command came late, see
    :func:`fda_experiments.identify.bag_arrays`).

    Raises
    ------
    fda_bringup.bag.BagReadError
        If a bag cannot be read or holds too few samples; FdaError if their periods differ.
    """
    from .identify import bag_arrays
    records, periods = [], set()
    for bag in bags:
        y, u, dt = bag_arrays(bag)
        records.append((y, u))
        periods.add(round(float(dt), 12))
    if len(periods) != 1:
        raise FdaError(f'the bags were sampled at different periods: {sorted(periods)} s')
    return records, periods.pop()


def split_records(records, split: float) -> tuple:
    """(fit parts, held-out parts): the first ``split`` of each record's (y, u), and the
    rest."""
    cuts = [int(split * len(y)) for y, _ in records]
    return ([(y[:c], u[:c]) for (y, u), c in zip(records, cuts)],
            [(y[c:], u[c:]) for (y, u), c in zip(records, cuts)])


def _joined(parts) -> tuple:
    """The (y, u) parts as one sequence, one NaN sample between two of them (no regressor row
    spans two records)."""
    gap = np.array([math.nan])
    ys = [a for y, _ in parts for a in (y, gap)][:-1]
    us = [a for _, u in parts for a in (u, gap)][:-1]
    return np.concatenate(ys), np.concatenate(us)


def noise_std_of(records) -> float:
    """The white measurement noise on y (output units), from the records' third differences
    (:func:`fda_experiments.identify.noise_std_estimate`: a second-order plant's own motion
    leaves the second differences of the noise's size), the median over records."""
    from .identify import noise_std_estimate
    return float(np.median([noise_std_estimate(y, order=3) for y, _ in records]))


def windowed_mean(e: np.ndarray, window: int) -> np.ndarray:
    """The mean of ``e`` over a time-shifting ``window`` of samples, one value per full window:
    the detection index of (3.57). Shape (len(e) - window + 1,)."""
    return np.convolve(e, np.ones(window) / window, mode='valid')


# -- the fit ---------------------------------------------------------------------------------
def fit_records(records, *, split: float = SPLIT, max_na: int = ARX_MAX_LAGS,
                noise: bool = True) -> dict:
    """The ARX nominal model of ``records`` for the regulator (one input, nb = 1, up to
    ``max_na`` output lags) and its validation figures.

    Each order is fitted on the records' first parts joined and scored by its mean free-run
    error over their held-out parts (:func:`_choose`).

    Returns
    -------
    dict
        ``model`` (ArxModel), ``orders`` (the candidates' table), ``noise_std`` (output
        units), ``fit_records`` and ``held_out_records`` (the (y, u) parts), ``held_out``
        (per record: ``one_step_rms``, ``free_run_rms``, ``range``, ``free_run_percent`` of
        the record's output range).
    """
    fit_parts, held_out = split_records(records, split)
    noise_std = noise_std_of(records) if noise else 0.0
    model, table = _choose(*_joined(fit_parts), held_out, max_na=max_na, noise_std=noise_std)
    return {'model': model, 'orders': table, 'noise_std': noise_std,
            'fit_records': fit_parts, 'held_out_records': held_out,
            'held_out': [_figures(model, y, u) for y, u in held_out]}


def _choose(fit_y, fit_u, held_out, *, max_na: int, noise_std: float,
            tolerance: float = 0.01) -> tuple:
    """The ARX(na, 1) with the least mean free-run RMS over the held-out parts, the smallest na
    within ``tolerance`` (relative) of the best (a larger model that fits the noise better
    does not win); returns it and the table of every candidate."""
    table, models = [], {}
    for na in range(1, max_na + 1):
        try:
            models[na] = fit_arx(fit_y, fit_u, na=na, nb=1, noise_std=noise_std)
        except ValueError:             # singular after the compensation: it loses
            continue
        scores = [validation_errors(models[na], y, u) for y, u in held_out]
        table.append({'na': na, 'nb': 1,
                      'one_step_rms': float(np.mean([e['one_step_rms'] for e in scores])),
                      'free_run_rms': float(np.mean([e['free_run_rms'] for e in scores]))})
    if not table:
        raise FdaError('no ARX order could be fitted to the record')
    if not math.isfinite(min(row['free_run_rms'] for row in table)):
        raise FdaError('every ARX order runs off on the held-out data: the record does not '
                       'excite the plant enough, or the plant is not stable open loop')
    # errors below 1e-9 of the output's size are rounding: they do not tell orders apart
    scale = max(float(np.nanmax(np.abs(y))) for y, _ in held_out)
    chosen = smallest_within(table, tolerance, floor=1e-9 * scale, size=lambda r: r['na'])
    return models[chosen['na']], table


def residual_threshold(records, model: ArxModel, *, window: int = WINDOW,
                       margin: float = MARGIN) -> dict:
    """The detection threshold suggested from the nominal residuals (§5.2, chapter VI):
    ``margin`` x the largest mean of |y(k+1) - N(Y_k, u(k))| over a time-shifting ``window``,
    over every record (output units); the first ``window`` residuals of a record (its start
    from rest) included, rows without their command left out."""
    peaks, rms, count = [], [], 0
    for y, u in records:
        with np.errstate(invalid='ignore'):
            e = np.abs(model.predict(y, u) - y[model.lag:])
        e = e[np.isfinite(e)]
        if len(e) < window:
            continue
        peaks.append(float(windowed_mean(e, window).max()))
        rms.append(float(np.sqrt(np.mean(e ** 2))))
        count += len(e)
    if not peaks:
        raise FdaError(f'need at least {window} residuals in a record')
    peak = max(peaks)
    return {'threshold': margin * peak, 'windowed_max': peak, 'residual_rms': max(rms),
            'window': int(window), 'margin': float(margin), 'samples': count}


# -- what it writes --------------------------------------------------------------------------
def model_params(model: ArxModel, dt: float) -> dict:
    """``plant.params`` of the identified ``arx`` plant, every lag up to ARX_MAX_LAGS named
    (the unused ones 0, so that a params file resets what an earlier fit set)."""
    params = {'dt': float(dt), **{f'a{i}': 0.0 for i in range(1, ARX_MAX_LAGS + 1)}}
    params.update(model.plant_params(dt))
    return params


def write_outputs(out, result: dict, *, dt: float, provenance: dict) -> dict:
    """Write the model files, the run params file, the report and the plots into ``out``;
    returns their paths by role (``model``, ``params``, ``report``, ``plots``; with an NN
    model also ``nn_model`` and ``nn_controller``)."""
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    threshold = float(result['residuals']['threshold'])
    summary = {'kind': result['kind'], 'orders': {'na': result['model'].na, 'nb': 1},
               'noise_std': result['noise_std'], 'held_out': result['held_out'],
               'residuals': result['residuals'], 'provenance': provenance}
    written = {}
    if result['kind'] == 'nn':
        block, overrides, header = _nn_files(out, result, dt=dt, written=written)
    else:
        params = model_params(result['model'], dt)
        block = {'plant': {'model': 'arx', 'params': params}}
        overrides = {'plant.model': 'arx', **{f'plant.params.{k}': v for k, v in params.items()}}
        header = ('# Nominal model identified by scripts/identify.sh --model arx: the plant '
                  'block of a\n# scenario (plant.model arx, docs/scenarios.md); identification: '
                  'how it was found\n')
    written['model'] = out / MODEL_FILE
    written['model'].write_text(header + yaml.safe_dump(
        {**block, 'identification': _plain(summary)}, sort_keys=False))
    written['params'] = out / RUN_PARAMS_FILE
    written['params'].write_text(
        '# The identified model and the suggested threshold of detector residual_abs, for\n'
        '# scripts/run.sh --scenario SCENARIO --params FILE\n'
        + yaml.safe_dump({**overrides, 'detector.threshold': threshold}, sort_keys=False))
    written['plots'] = plot_validation(result, dt=dt, out_dir=out / 'plots')
    written['report'] = out / REPORT_FILE
    written['report'].write_text(report_text(result, dt=dt, provenance=provenance,
                                             plots=written['plots'], out=out))
    return written


def _nn_files(out: pathlib.Path, result: dict, *, dt: float, written: dict) -> tuple:
    """Write the NN model and controller files; returns the scenario blocks that use them, the
    run params that set them, and the model file's header."""
    from fda_core.nn_models import format_model_json
    paths = {}
    for role, data in (('nn_model', result['model'].data), ('nn_controller',
                                                            result['controller'])):
        paths[role] = written[role] = (out / f'{data["name"]}.json').resolve()
        paths[role].write_text(format_model_json(data))
    # the plant block sizes the graph in hardware mode and is the simulated plant in lock-step:
    # the ARX fit of the same records; the regulator and the detector predict with the NN
    params = model_params(result['arx'], dt)
    plant = {'model': 'arx', 'params': params}
    regulator = {'nominal': 'nn', 'nominal_model': str(paths['nn_model']),
                 'nominal_controller': str(paths['nn_controller'])}
    overrides = {'plant.model': 'arx', **{f'plant.params.{k}': v for k, v in params.items()},
                 **{f'regulator.{k}': v for k, v in regulator.items()}}
    header = ('# Nominal NN model and controller identified by scripts/identify.sh --model nn '
              '(4.12), 4.3.1:\n# the plant and regulator blocks of a scenario that uses them '
              '(docs/scenarios.md)\n')
    return {'plant': plant, 'regulator': regulator}, overrides, header


def _plain(value):
    """``value`` with numpy scalars and tuples turned into YAML's plain types."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value)
    if isinstance(value, (np.integer, int)) and not isinstance(value, bool):
        return int(value)
    return value


def plot_validation(result: dict, *, dt: float, out_dir) -> list:
    """One figure per record: its held-out part measured, predicted one step ahead, and run
    free from its first samples; returns the files."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    model, files = result['model'], []
    for i, (y, u) in enumerate(result['held_out_records']):
        t = np.arange(len(y)) * dt
        with np.errstate(invalid='ignore'):
            one_step = model.predict(y, u)
            free = model.free_run(y, held(u))
        fig, (top, bottom) = plt.subplots(2, 1, figsize=(8.0, 5.6), sharex=True)
        top.plot(t, y, 'k', lw=1.0, label='measured y')
        top.plot(t[model.lag:], one_step, 'C0', lw=0.8, label='one step ahead')
        top.plot(t, free, 'C3--', lw=0.9, label='free run (recorded u only)')
        figure = result['held_out'][i]
        top.set_title(f'held-out data, record {i + 1}: free-run RMS '
                      f'{figure["free_run_rms"]:.3g} ({figure["free_run_percent"]:.2f} % of '
                      f'the range), one-step RMS {figure["one_step_rms"]:.3g}', fontsize=9)
        top.set_ylabel('y')
        top.legend(fontsize=8, loc='upper right')
        bottom.step(t, u, 'C2', lw=0.8, where='post')
        bottom.set_ylabel('u applied')
        bottom.set_xlabel('time in the held-out part (s)')
        fig.tight_layout()
        path = out_dir / f'validation_{i + 1}.png'
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files.append(path)
    return files


def report_text(result: dict, *, dt: float, provenance: dict, plots, out) -> str:
    """The report: the chosen model, the order table, the held-out errors, the threshold."""
    model, res = result['model'], result['residuals']
    params = model_params(result.get('arx', model), dt)
    lines = ['# Identification of a bridged plant', '',
             f'Records: {", ".join(provenance["bags"])} ({provenance["samples"]} samples at '
             f'{dt:g} s); the first {100 * provenance["split"]:.0f} % of each fits, the rest '
             f'validates.', '',
             _model_line(result, params), '',
             f'Measurement noise on y estimated at {result["noise_std"]:.4g} (output units, '
             'from the third differences); the fit compensates its bias.', '',
             '| na | one-step RMS | free-run RMS |', '|---|---|---|']
    lines += [f'| {r["na"]} | {r["one_step_rms"]:.4g} | {r["free_run_rms"]:.4g} |'
              for r in result['orders']]
    lines += ['', f'Chosen: na = {model.na} (the smallest within 1 % of the best free run).',
              '', '| held-out record | range of y | one-step RMS | free-run RMS | free run, % '
              'of range |', '|---|---|---|---|---|']
    lines += [f'| {i + 1} | {h["range"]:.4g} | {h["one_step_rms"]:.4g} | '
              f'{h["free_run_rms"]:.4g} | {h["free_run_percent"]:.2f} |'
              for i, h in enumerate(result['held_out'])]
    lines += ['', f'Suggested detection threshold (detector `residual_abs`, window '
              f'{res["window"]}): {res["margin"]:g} x the largest windowed mean of |y(k+1) - '
              f'N(Y_k, u(k))| = {res["margin"]:g} x {res["windowed_max"]:.4g} = '
              f'**{res["threshold"]:.4g}** (output units; {res["samples"]} residuals).', '']
    lines += [f'![validation {i + 1}]({pathlib.Path(p).relative_to(out)})'
              for i, p in enumerate(plots)]
    lines += ['', f'Written: `{MODEL_FILE}` (the plant block), `{RUN_PARAMS_FILE}` (for '
              '`scripts/run.sh --params`).', '']
    return '\n'.join(lines)


def _model_line(result: dict, params: dict) -> str:
    arx = result.get('arx', result['model'])
    line = f'ARX (`plant.model: arx`): y(k+1) = {_equation(params, arx.na)}'
    if result['kind'] != 'nn':
        return 'Model: ' + line
    layers = result['model'].data['layers']
    return (f'Model: the NN (4.12) {"-".join(map(str, layers))} on '
            f'{", ".join(result["model"].data["inputs"])} (`regulator.nominal_model`), with its '
            f'NN controller (section 4.3.1, `regulator.nominal_controller`: '
            f'{result["controller"]["training"]["kept"]} rows sampled through the model). The '
            f'ARX fit that chose the lags: {line}. The table below scores the NN on the '
            'held-out data.')


def _equation(params: dict, na: int) -> str:
    terms = [f'{params[f"a{i + 1}"]:.6g} y(k{"-" + str(i) if i else ""})' for i in range(na)]
    terms += [f'{params["b"]:.6g} u(k)', f'{params["c"]:.4g}']
    return ' + '.join(terms).replace('+ -', '- ')


def identify_records(records, *, dt: float, split: float = SPLIT, margin: float = MARGIN,
                     kind: str = 'arx', hidden: int | None = None, seed: int = 0) -> dict:
    """The nominal model of ``records`` of ``kind`` (``'arx'``, or ``'nn'``: the (4.12) MLP
    with the output lags the ARX selection found, and its NN controller, see
    :mod:`fda_experiments.identify_nn`), the suggested threshold and the held-out parts."""
    result = fit_records(records, split=split)
    result['kind'] = kind
    if kind == 'nn':
        from .identify_nn import HIDDEN, NnPredictor, fit_nn_controller, fit_nn_model
        fit_parts = result['fit_records']
        hidden = hidden or HIDDEN
        data = fit_nn_model(fit_parts, result['model'].na, hidden=hidden, seed=seed)
        result['arx'] = result['model']
        result['model'] = NnPredictor(data)
        result['controller'] = fit_nn_controller(data, fit_parts, hidden=hidden, seed=seed)
        result['held_out'] = [_figures(result['model'], y, u)
                              for y, u in result['held_out_records']]
    elif kind != 'arx':
        raise FdaError(f'--model: arx or nn, got {kind!r}')
    result['residuals'] = residual_threshold(records, result['model'], margin=margin)
    return result


def _figures(model, y, u) -> dict:
    errors = validation_errors(model, y, u)
    span = float(np.nanmax(y) - np.nanmin(y))
    return {**errors, 'range': span,
            'free_run_percent': 100.0 * errors['free_run_rms'] / span if span > 0 else math.inf}


# -- the ROS run -----------------------------------------------------------------------------
def record_excitation(out_dir, *, bridge_file, steps: int, driver: str = '', seed: int = 0,
                      ros_params=None, timeout: float | None = None) -> pathlib.Path:
    """Excite the plant behind the bridge of ``bridge_file`` for ``steps`` samples and record
    ``out_dir/bag`` (``plant/output``, ``regulator/command``), in real time, one process.

    Parameters
    ----------
    out_dir : str or path
        Folder of the run; ``bag`` must not exist in it.
    bridge_file : str or path
        The bridge params file, with an ``excitation`` block (:func:`excitation_spec`).
    steps : int
        Samples to record.
    driver : str
        ``'pendulum'``: start the simulated pendulum driver (seed ``seed``); ``''``: your
        driver serves the file's topics.
    ros_params : str or path or None
        A ROS params YAML merged over the generated one (e.g. the pendulum driver's constants).
    timeout : float or None
        Give up after this many seconds; default 30 s + 3 x the run's nominal length.

    Returns
    -------
    pathlib.Path
        The bag folder.
    """
    from fda_bringup.graph import merge_ros_params
    from fda_plant.bridge_node import BridgeNode
    from fda_plant.pendulum_driver_node import PendulumDriverNode
    from .identify import excitation_bag, excitation_node, record_excitation_run
    spec = excitation_spec(bridge_file)
    signal = excitation(spec, steps + 1)
    bridge = str(pathlib.Path(bridge_file).resolve())
    params = {'bridge': {'ros__parameters': {'config': bridge,
                                             'command_publisher': 'excitation'}}}
    if driver == 'pendulum':
        params['pendulum_driver'] = {'ros__parameters': {'rate': 1.0 / spec.period,
                                                         'seed': int(seed)}}
    elif driver:
        raise FdaError(f'--driver: the simulated driver here is pendulum, got {driver!r}')
    if ros_params:
        params = merge_ros_params(params, ros_params)
    bag = excitation_bag(out_dir)

    def nodes(on_step):
        made = [excitation_node(lambda k: [float(signal[min(k, steps)])], on_step=on_step),
                BridgeNode(name='bridge')]
        return made + ([PendulumDriverNode()] if driver else [])
    return record_excitation_run(nodes, bag=bag, params=params, steps=steps,
                                 timeout=timeout or 30.0 + 3.0 * steps * spec.period)


# -- the command line ------------------------------------------------------------------------
def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog='identify.sh', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--excite', action='store_true',
                    help='drive the bridged plant with the excitation of the bridge file and '
                    'record the bag (real time)')
    ap.add_argument('--bridge', default=None, metavar='FILE',
                    help='bridge params file (with an excitation block), e.g. '
                    'config/bridges/pendulum.yaml')
    ap.add_argument('--driver', default='', choices=('', 'pendulum'),
                    help='simulated driver to start in front of the bridge (default: none, '
                    'your driver)')
    ap.add_argument('--steps', type=int, default=6000, help='samples of the excitation '
                    '(default: %(default)s)')
    ap.add_argument('--seed', type=int, default=0, help='seed of the simulated driver\'s noise')
    ap.add_argument('--ros-params', default=None, metavar='FILE',
                    help='ROS params YAML merged over the generated one')
    ap.add_argument('--from-bag', nargs='+', default=None, metavar='RUN',
                    help='fit these recorded runs (run or bag folders); runs nothing')
    ap.add_argument('--model', default=None, choices=('arx', 'nn'),
                    help='fit the nominal model: arx (least squares, orders on the held-out '
                    'data), or nn (the (4.12) MLP with those lags and its NN controller)')
    ap.add_argument('--hidden', type=int, default=None,
                    help='--model nn: hidden neurons of both networks (default: 10)')
    ap.add_argument('--margin', type=float, default=MARGIN,
                    help='threshold = margin x max windowed residual (default: %(default)s)')
    ap.add_argument('--out', default=None, help='folder of the run and the model files '
                    '(default: runs/identify-<time>; with --from-bag: the first run\'s folder)')
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        if args.excite == bool(args.from_bag):
            raise FdaError('give either --excite (with --bridge) or --from-bag RUN ...')
        if args.from_bag:
            if args.model is None:
                raise FdaError('--from-bag needs --model arx or nn')
            bags = [pathlib.Path(b) for b in args.from_bag]
            first = bags[0]
            out = pathlib.Path(args.out) if args.out else (
                first if (first / 'bag').is_dir() else first.parent)
        else:
            if not args.bridge:
                raise FdaError('--excite needs --bridge FILE (its excitation block)')
            stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
            root = pathlib.Path(os.environ.get('FDA_ROOT', '.'))
            out = pathlib.Path(args.out) if args.out else root / 'runs' / f'identify-{stamp}'
            print(f'[identify] exciting the plant behind {args.bridge} for {args.steps} '
                  f'steps -> {out}', flush=True)
            bags = [record_excitation(out, bridge_file=args.bridge, steps=args.steps,
                                      driver=args.driver, seed=args.seed,
                                      ros_params=args.ros_params)]
            print(f'[identify] recorded {bags[0]}', flush=True)
        if args.model is None:
            return 0
        records, dt = read_records(bags)
        result = identify_records(records, dt=dt, margin=args.margin, kind=args.model,
                                  hidden=args.hidden, seed=args.seed)
        provenance = {'bags': [str(b) for b in bags], 'split': SPLIT,
                      'samples': int(sum(len(y) for y, _ in records)),
                      'date': datetime.datetime.now().isoformat(timespec='seconds')}
        written = write_outputs(out, result, dt=dt, provenance=provenance)
    except (FdaError, ValueError, OSError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    worst = max(h['free_run_percent'] for h in result['held_out'])
    print(f'[identify] {args.model} na = {result["model"].na}: held-out free-run RMS at most '
          f'{worst:.2f} % of the output range; threshold {result["residuals"]["threshold"]:.4g}'
          f'\n[identify] wrote {written["model"]}, {written["params"]}, {written["report"]}',
          flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
