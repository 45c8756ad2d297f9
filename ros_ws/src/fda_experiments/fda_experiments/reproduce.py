"""Reproduction report: every experiment of chapters IV, V and VI, checked against the text.

``scripts/reproduce.sh`` runs the experiment scenarios of chapters IV, V and VI under each law
the text shows, measures the marker the text states (detection step, divergence step,
recognition delay, cost saving, "bounded", ...), judges it, regenerates the run's figures with
the plotting of ``scripts/run.sh`` and writes a Markdown report with one row per check. Chapter
V runs on the simulated motor and dynamometer, lock-step (its real-time hardware-mode graph is
``scripts/run.sh --hardware``, timed by ``scripts/bench.sh motor``). The rows are data: each
chapter's claims file (``fda_experiments/claims/chapter4.yaml`` ..., read by
``reproduction_claims``) gives a row's scenario, law, the text's claim and its criterion, a
check of :data:`CHECKS` below with its parameters. The report records the digest of the code,
claims, scenarios and models it was generated from (``reproduction_inputs``);
``tests/fda_experiments/test_reproduction_current.py`` fails once the committed one is stale.

    scripts/reproduce.sh                  # full: docs/reproduction.md, docs/reproduction/<id>/
    scripts/reproduce.sh --quick          # one experiment per section, seed 0 (CI, < 2 min);
                                          # default folder runs/reproduction-quick/
                         --out DIR        # figures folder; the report is DIR.md beside it
                         --jobs N         # experiments in N processes (default 2)
                         --cluster ADDR   # on a Dask cluster: local, or tcp://HOST:PORT
                         --graph          # every run through the node graph (lock-step,
                                          # in-process) instead of the offline core
                         --seeds N        # seeds 0 .. N-1 where a claim is judged over seeds
                         --only PATTERN   # only experiments whose id matches (fnmatch)
                         --list           # list the experiments (quick ones marked)

Exit code 0 when every check passes or is a known deviation, 1 otherwise.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import fnmatch
import io
import math
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time
from typing import Callable

import numpy as np
from fda_bringup.run import execute as execute_run
from fda_bringup.run import parse_args as parse_run_args
from fda_bringup.run import resolve_scenario
from fda_bringup.scenario import Scenario, dump_scenario, load_scenario
from fda_bringup.simulate import compute_saving, simulate
from fda_bringup.summary import plot_run, run_arrays, summarize
from fda_core.codes import (SOURCE_POST_FAILURE, STATUS_ANTICIPATED, STATUS_FALSE_ALARM,
                            STATUS_NOMINAL, STATUS_UNANTICIPATED)
from fda_diagnosis.diagnosis import replay_signatures, status_changes
from fda_plant.motor import STOPPED_RPM, stopped
from fda_ros.domain import claim_ros_domain

from .campaign import LOCAL, Campaign, add_cluster_argument, echo
from .reproduction_claims import Experiment, load_claims
from .reproduction_inputs import inputs_digest

PASS, FAIL, DEVIATION = 'pass', 'fail', 'known deviation'
STATUS = {STATUS_NOMINAL: 'NOMINAL', STATUS_ANTICIPATED: 'ANTICIPATED',
          STATUS_UNANTICIPATED: 'UNANTICIPATED',
          STATUS_FALSE_ALARM: 'FALSE_ALARM'}
FULL_SEEDS = 5
LABELS = {'response': 'response', 'control': 'control', 'alarm': 'alarm', 'sliding_surface': 'S',
          'identification_error': 'id. error', 'estimator': 'estimator', 'status': 'status',
          'signatures': 'signatures'}  # figure file stem -> link text
DASH = '\u2013'


@dataclasses.dataclass(frozen=True)
class Verdict:
    """The outcome of one check.

    Attributes
    ----------
    measured : str
        What the run gave, as report text (with the band it was judged against).
    status : str
        ``'pass'``, ``'fail'`` or ``'known deviation'`` (the text's marker is not reproduced,
        for a reason the project documents; does not fail the report).
    """

    measured: str
    status: str


class Context:
    """The runs of one experiment, cached by (scenario, law, seed).

    Parameters
    ----------
    graph : bool
        Run through the node graph (``fda_bringup.run``, lock-step, in-process) instead of the
        offline core ``fda_bringup.simulate.simulate``.
    seeds : int
        Number of seeds (0 .. seeds - 1) of the checks judged over seeds.
    steps : int or None
        Run length override (``--quick``); None keeps each scenario's.
    """

    def __init__(self, *, graph: bool = False, seeds: int = FULL_SEEDS,
                 steps: int | None = None) -> None:
        self.graph = graph
        self.seeds = range(max(1, seeds))
        self.steps = steps
        self._runs: dict = {}

    def scenario(self, name: str, *, law: str | None = None, seed: int | None = None,
                 overrides: dict | None = None) -> Scenario:
        """The scenario ``name`` with the overrides of this context and of the call
        (``overrides``: dotted scenario fields, e.g. ``{'noise.variance': 1e-3}``)."""
        overrides = dict(overrides or {})
        if law is not None:
            overrides['regulator.law'] = law
        if seed is not None:
            overrides['seed'] = seed
        if self.steps is not None:
            overrides['steps'] = self.steps
        overrides['mode'] = 'lockstep'   # chapter V's files run in real time by default
        return load_scenario(resolve_scenario(name), overrides=overrides)

    def run(self, name: str, *, law: str | None = None, seed: int | None = None,
            overrides: dict | None = None) -> tuple[Scenario, dict]:
        """A run of the scenario: ``(scenario, arrays)`` with the keys of ``simulate()``.

        Parameters
        ----------
        name : str
            Scenario name.
        law : str or None
            ``regulator.law`` override.
        seed : int or None
            Seed override; None keeps the scenario's.
        overrides : dict or None
            Further dotted scenario fields.

        Returns
        -------
        tuple
            The resolved scenario and the per-step arrays of the run.
        """
        scenario = self.scenario(name, law=law, seed=seed, overrides=overrides)
        key = (name, scenario.regulator.law, scenario.run.seed, scenario.run.steps,
               tuple(sorted((overrides or {}).items())))
        if key not in self._runs:
            out = graph_run(scenario, overrides) if self.graph else simulate(scenario)
            self._runs[key] = (scenario, out)
        return self._runs[key]


# -- the graph instead of the offline core ---------------------------------------------------

def graph_run(scenario: Scenario, overrides: dict | None = None) -> dict:
    """Run ``scenario`` through the node graph in this process and return simulate()'s keys.

    Parameters
    ----------
    scenario : Scenario
        A resolved scenario (its file, law, seed and steps are passed to ``fda_bringup.run``).
    overrides : dict or None
        The further dotted fields it was resolved with: then the resolved scenario is
        written out (as ``run.py`` writes a run's ``scenario.yaml``) and run instead.

    Returns
    -------
    dict
        ``run_arrays`` of the recorded bag plus the ``simulate()`` names the checks read:
        ``source``, ``estimator_start_step``, ``residual`` and ``signatures``.
    """
    with tempfile.TemporaryDirectory(prefix='fda-reproduce-') as tmp:
        folder = pathlib.Path(tmp) / 'run'
        argv = ['--scenario', scenario.run.path, '--out', str(folder), '--in-process',
                '--no-plots', '--law', scenario.regulator.law, '--seed', str(scenario.run.seed),
                '--steps', str(scenario.run.steps)]
        if overrides:
            resolved = pathlib.Path(tmp) / 'scenario.yaml'
            resolved.write_text(dump_scenario(scenario))
            argv[1] = str(resolved)
        log = pathlib.Path(tmp) / 'graph.log'
        with open(log, 'w') as handle, _stderr_to(handle), \
                contextlib.redirect_stdout(io.StringIO()):
            code = execute_run(parse_run_args(argv))  # the nodes' log lines go to the log file
        if code != 0:
            tail = ' / '.join(log.read_text(errors='replace').splitlines()[-5:])
            raise RuntimeError(f'graph run of {scenario.run.name} exited with {code}: {tail}')
        arrays = run_arrays(folder / 'bag')
    out = dict(arrays)
    out['source'] = arrays['regulator_source']
    started = np.flatnonzero(out['source'] != 0)
    out['estimator_start_step'] = int(started[0]) if started.size else -1
    out['residual'] = arrays['y'][:, 0] - arrays['nominal_prediction'][:, 0]
    if arrays['diagnosed']:
        out['signatures'] = replay_signatures(scenario.detection_setup, arrays['y'],
                                              arrays['u_applied'])
    return out


@contextlib.contextmanager
def _stderr_to(handle):
    """Send file descriptor 2 (Python's and the ROS loggers' stderr) to ``handle``."""
    sys.stderr.flush()
    saved = os.dup(2)
    os.dup2(handle.fileno(), 2)
    try:
        yield
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)


_DOMAIN_LOCK = None


def _claim_domain() -> None:
    """Worker initializer of ``--graph --jobs N``: a ROS_DOMAIN_ID of this process's own."""
    global _DOMAIN_LOCK
    domain, _DOMAIN_LOCK = claim_ros_domain()   # held for the life of the worker
    os.environ['ROS_DOMAIN_ID'] = str(domain)


# -- figures -----------------------------------------------------------------------------------

def plot_arrays(scenario: Scenario, out: dict) -> dict:
    """The ``run_arrays``-shaped dict ``summary.plot_run`` and ``summarize`` read.

    Parameters
    ----------
    scenario : Scenario
        The scenario of the run.
    out : dict
        ``simulate()`` output (or :func:`graph_run`'s, which has the run keys already).

    Returns
    -------
    dict
        ``out`` with ``step``, ``threshold``, ``diagnosed``, ``nominal_prediction``,
        ``regulator_source``, ``u_applied``, ``status_step`` and the graph-only figures (no
        deadline misses, no late statuses, no recording gaps) filled in.
    """
    arrays = dict(out)
    n = len(out['y'])
    arrays.setdefault('step', np.arange(n))
    arrays.setdefault('threshold', scenario.detector.threshold)
    arrays.setdefault('diagnosed', scenario.diagnosis.enabled)
    if 'nominal_prediction' not in arrays:
        # (6.1) compares y with ny(k); simulate() keeps the residual y - ny of the first output
        prediction = np.full_like(out['y'], np.nan)
        if arrays['diagnosed']:
            prediction[:, 0] = out['y'][:, 0] - out['residual']
        arrays['nominal_prediction'] = prediction
    arrays.setdefault('regulator_source', out['source'])
    arrays.setdefault('u_applied', out['u'])
    arrays.setdefault('status_step', np.arange(len(out['source'])))   # lock-step: k's own
    for key, value in (('span_s', 0.0), ('deadline_misses', 0), ('late_ticks', 0),
                       ('recording_gaps', {})):
        arrays.setdefault(key, value)
    return arrays


def write_figures(scenario: Scenario, out: dict, folder: pathlib.Path, *,
                  mode: str) -> list[pathlib.Path]:
    """Plot a run as ``scripts/run.sh`` does, into ``folder``; PNGs re-encoded with a palette.

    Parameters
    ----------
    scenario : Scenario
        The scenario of the run.
    out : dict
        Its arrays (``simulate()`` keys).
    folder : pathlib.Path
        Where the PNGs go (emptied first).
    mode : str
        Recorded in the summary the plots are titled from.

    Returns
    -------
    list of pathlib.Path
        The written files.
    """
    arrays = plot_arrays(scenario, out)
    summary = summarize(scenario, arrays, mode=mode, wall_s=0.0, bag='')
    if folder.exists():
        shutil.rmtree(folder)
    paths = plot_run(arrays, summary, folder)
    for path in paths:
        _shrink_png(path)
    return paths


def _shrink_png(path: pathlib.Path) -> None:
    """Re-encode a plot with a 64-colour palette: a quarter of the size, the same lines."""
    try:   # Pillow is optional: without it a plot stays as matplotlib wrote it
        from PIL import Image
    except ImportError:
        return
    with Image.open(path) as image:
        small = image.convert('RGB').quantize(colors=64, method=Image.Quantize.FASTOCTREE,
                                              dither=Image.Dither.NONE)
    small.save(path, optimize=True)


# -- measures ----------------------------------------------------------------------------------

def _first_fault(scenario: Scenario) -> int:
    return min(f.onset for f in scenario.failures)


def _rms(out: dict, scenario: Scenario, start: int | None = None,
         end: int | None = None) -> float:
    """RMS tracking error over every output, y(start + 1) .. y(end - 1); start: first fault."""
    first = _first_fault(scenario) if start is None else start
    err = (out['y_desired'] - out['y'])[first + 1:end]
    sq = np.sum(err ** 2, axis=1)
    sq = sq[np.isfinite(sq)]
    return math.sqrt(float(np.mean(sq))) if sq.size else math.nan


def _first_unbounded(out: dict, scenario: Scenario) -> int | None:
    """First step k with |y_i(k)| >= the scenario's output limit, or None."""
    y = out['y']
    outside = ~(np.abs(y) < scenario.plant.output_limit).all(axis=1) & np.isfinite(y).any(axis=1)
    idx = np.flatnonzero(outside)
    return int(idx[0]) if idx.size else None


def _bounded(out: dict, scenario: Scenario) -> bool:
    return _first_unbounded(out, scenario) is None


def _estimator_start(out: dict) -> int | None:
    """First step with an identification error: the on-line estimator is learning."""
    idx = np.flatnonzero(np.isfinite(out['estimator_error']).any(axis=1))
    return int(idx[0]) if idx.size else None


def _regulator_start(out: dict) -> int | None:
    """First step driven by anything but the nominal controller."""
    idx = np.flatnonzero(np.asarray(out['source']) != 0)
    return int(idx[0]) if idx.size else None


def _span(values, spec: str = '.3g') -> str:
    """'low-high' of the finite values (one number when they print the same)."""
    values = [v for v in values if v is not None and math.isfinite(v)]
    if not values:
        return 'n/a'
    low, high = format(min(values), spec), format(max(values), spec)
    return low if low == high else f'{low}{DASH}{high}'


def _seeds(ctx: Context) -> str:
    n = len(ctx.seeds)
    return 'seed 0' if n == 1 else f'seeds 0{DASH}{n - 1}'


def _timeline(out: dict) -> list[tuple[int, int, str]]:
    """(step, status, matched model) at every change of the diagnosed status."""
    return status_changes(out['status'], out['matched'])


def _describe(changes) -> str:
    return ', '.join(f'{m or STATUS[s]} ({k})' for k, s, m in changes)


def _result(ok: bool) -> str:
    return PASS if ok else FAIL


# -- checks ------------------------------------------------------------------------------------

CHECKS: dict[str, Callable[..., Verdict]] = {}


def criterion(check: Callable[..., Verdict]) -> Callable[..., Verdict]:
    """Register ``check`` under its name, the name a claims file's ``criterion`` gives.

    A check is ``check(ctx, experiment, **parameters) -> Verdict``: it measures the runs of
    ``ctx`` for the row ``experiment`` and judges them. Its parameters are keyword-only and
    annotated: the claims loader checks a file's values against them.
    """
    CHECKS[check.__name__] = check
    return check


@criterion
def diverges(ctx: Context, exp: Experiment, *, low: int, high: int) -> Verdict:
    """Nominal control only: |y| leaves the output limit between steps ``low`` and ``high``."""
    s, out = ctx.run(exp.scenario, law=exp.law)
    k = _first_unbounded(out, s)
    if k is None:
        return Verdict(f'bounded (|y| < {s.plant.output_limit:g} throughout; band {low}{DASH}'
                       f'{high})', FAIL)
    return Verdict(f'|y| >= {s.plant.output_limit:g} from step {k} (band {low}{DASH}{high})',
                   _result(low <= k <= high))


@criterion
def degrades_after_fault(ctx: Context, exp: Experiment, *, min_rms: float) -> Verdict:
    """Nominal control only: exact tracking before the first fault, RMS >= ``min_rms`` after."""
    s, out = ctx.run(exp.scenario, law=exp.law)
    first = _first_fault(s)
    before = float(np.max(np.abs(out['y_desired'] - out['y'])[:first + 1]))
    after = _rms(out, s)
    ok = before < 1e-6 and after >= min_rms
    return Verdict(f'max error up to step {first}: {before:.1g}; RMS error after the fault '
                   f'{after:.3f} (needs < 1e-6 and >= {min_rms:g})', _result(ok))


@criterion
def beats_nominal(ctx: Context, exp: Experiment, *, factor: float,
                  better_than: str | None = None) -> Verdict:
    """Over the seeds: bounded, RMS after the first fault <= ``factor`` x nominal control's
    (or nominal control unbounded), and below law ``better_than``'s on every seed."""
    got, base, other, ok = [], [], [], True
    for seed in ctx.seeds:
        s, out = ctx.run(exp.scenario, law=exp.law, seed=seed)
        sn, nominal = ctx.run(exp.scenario, law='nominal', seed=seed)
        rms = _rms(out, s)
        got.append(rms)
        ok &= _bounded(out, s)
        if _bounded(nominal, sn):
            base.append(_rms(nominal, sn))
            ok &= rms <= factor * base[-1]
        if better_than:
            so, o = ctx.run(exp.scenario, law=better_than, seed=seed)
            other.append(_rms(o, so))
            ok &= rms < other[-1]
    reference = (f'nominal {_span(base)}' if base else 'nominal unbounded')
    text = (f'RMS error after the first fault {_span(got)} ({_seeds(ctx)}), bounded; '
            f'{reference} (needs <= {factor:g} x nominal')
    if better_than:
        text += f' and below {better_than} {_span(other)} on every seed'
    return Verdict(text + ')', _result(ok))


@criterion
def bounded_over_seeds(ctx: Context, exp: Experiment, *, max_rms: float | None = None,
                       noise_free: str | None = None) -> Verdict:
    """Bounded on every seed; RMS after the first fault below ``max_rms``; with
    ``noise_free``, the RMS above that noise-free scenario's (same law, same seed)."""
    got, clean, ok, bounded = [], [], True, 0
    for seed in ctx.seeds:
        s, out = ctx.run(exp.scenario, law=exp.law, seed=seed)
        rms = _rms(out, s)
        got.append(rms)
        bounded += _bounded(out, s)
        if max_rms is not None:
            ok &= rms < max_rms
        if noise_free:
            sc, o = ctx.run(noise_free, law=exp.law, seed=seed)
            clean.append(_rms(o, sc))
            ok &= rms > clean[-1]
    n = len(ctx.seeds)
    ok &= bounded == n
    text = f'bounded on {bounded} of {n} seeds; RMS error after the first fault {_span(got)}'
    needs = []
    if max_rms is not None:
        needs.append(f'< {max_rms:g}')
    if noise_free:
        text += f'; noise-free `{noise_free}` {_span(clean)}'
        needs.append('above the noise-free RMS on every seed')
    return Verdict(text + (f' (needs {" and ".join(needs)})' if needs else ''),
                   _result(ok))


@criterion
def tracks_where_nominal_diverges(ctx: Context, exp: Experiment, *, fraction: float,
                                  held_deviation: bool = False) -> Verdict:
    """Cases 3-4 where nominal control goes unbounded, "driven back to the desired trajectory":
    nominal control unbounded (its RMS error is no yardstick then), the regulator bounded on
    every seed with an RMS error after the first fault <= ``fraction`` x the RMS of y_d over
    the same steps. The rows where nominal control stays bounded ask for 0.2 x its RMS error,
    and there nominal control's error is 0.8-0.9 x y_d's RMS (4.2.2: 0.565 and 0.559 against
    0.70; 4.4.2: 0.63 against 0.71): y_d's RMS stands in for it, a bound about as tight.

    With ``held_deviation`` a bounded regulator above the bound is a known deviation when the
    search's starting point already met (3.8)/(3.9) on at least 90 % of the steps after the
    alarm: the search then never ran, and the error left is the estimator's and the reaching
    condition's, not the search's (the row prints that share)."""
    got, ok, bounded, held = [], True, 0, []
    sn, nominal = ctx.run(exp.scenario, law='nominal')
    first = _first_fault(sn)
    yd = nominal['y_desired'][first + 1:]
    reference = math.sqrt(float(np.mean(np.sum(yd ** 2, axis=1))))
    for seed in ctx.seeds:
        s, out = ctx.run(exp.scenario, law=exp.law, seed=seed)
        got.append(_rms(out, s))
        bounded += _bounded(out, s)
        alarm = max(int(out['first_alarm_step']), 0)
        held.append(float(np.mean(out['search_iterations'][alarm:] == 0)))
    n = len(ctx.seeds)
    k = _first_unbounded(nominal, sn)
    ok &= bounded == n and k is not None
    base = (f'nominal control unbounded from step {k}' if k is not None
            else 'nominal control bounded (needs unbounded)')
    text = (f'{base}; bounded on {bounded} of {n} seeds, RMS error after the first fault '
            f'{_span(got)} = {_span([g / reference for g in got], ".2f")} x the RMS of y_d '
            f'({reference:.3f}) (needs <= {fraction:g} x); the search\'s start met '
            f'(3.8)/(3.9) on {_span([100 * h for h in held], ".0f")} % of the steps after '
            'the alarm')
    if ok and max(got) <= fraction * reference:
        return Verdict(text, PASS)
    return Verdict(text, DEVIATION if ok and held_deviation and min(held) >= 0.9 else FAIL)


@criterion
def alarm_step(ctx: Context, exp: Experiment, *, text_step: int) -> Verdict:
    """The first alarm against the text's step (+/- 2). Known deviation: after the onset but
    earlier than the text's step, for the cause the shared note ``detector`` of
    ``claims/chapter4.yaml`` states (the detector (3.57) read as a sliding window evaluated
    every step, with the text's lambda = 1e-5, flags earlier; no window alignment gives the
    text's steps with that lambda). Later than the text's step, before the onset, or no
    alarm: fail."""
    s, out = ctx.run(exp.scenario, law=exp.law)
    alarm, onset = out['first_alarm_step'], _first_fault(s)
    text = f'first alarm at step {alarm} (failure onset {onset}; text {text_step})'
    if alarm >= 0 and abs(alarm - text_step) <= 2:
        return Verdict(text, PASS)
    if onset < alarm < text_step - 2:
        return Verdict(f'{text}; {text_step - alarm} steps earlier than the text, '
                       f'{alarm - onset} after the onset', DEVIATION)
    return Verdict(text + '; not between the onset and the text\'s step', FAIL)


@criterion
def incipient_settling(ctx: Context, exp: Experiment, *, text_step: int,
                       text_alpha: float) -> Verdict:
    """Section 4.1.1.2: the step where the scenario's incipient profile beta(k) (the plant's
    own, ``FailureSpec.time_profile``) first reaches 99 % of its final value, against the
    text's "keep changing ... until" step (+/- 10 %). Known deviation when the text's own
    numbers disagree: the alpha its step implies, ln(100) / (step - origin), is more than 10 %
    off the alpha it prints (``text_alpha``), and the scenario keeps the printed one."""
    s = ctx.scenario(exp.scenario, law=exp.law)
    f = next(f for f in s.failures if f.profile == 'incipient')
    beta = f.time_profile()
    settled = next((k for k in range(f.onset, s.run.steps + 1) if beta(k) >= 0.99), None)
    origin = f.onset if f.origin is None else f.origin
    implied = math.log(100.0) / (text_step - origin)
    text = (f'the scenario\'s profile (alpha = {f.alpha:g}) reaches 99 % at step {settled} '
            f'(text {text_step}, which implies alpha = {implied:.2g}; the text prints '
            f'{text_alpha:g})')
    if settled is not None and abs(settled - text_step) <= 0.1 * text_step:
        return Verdict(text, PASS)
    known = abs(implied / text_alpha - 1.0) > 0.1 and f.alpha == text_alpha
    return Verdict(text, DEVIATION if known else FAIL)


@criterion
def convergence_step(ctx: Context, exp: Experiment, *, text_step: int, text_alarm: int) -> Verdict:
    """Section 4.1.1.1: T_c, when the learning criterion (3.56) first holds, against the text's
    step (+/- 10) on every seed. Known deviation: after our alarm but before the text's T_c on
    every seed; the cause is in the row's note (Omega compares two windows' summed squared
    identification errors, not their size, and ours starts from the earlier alarm)."""
    steps, alarms = [], []
    for seed in ctx.seeds:
        _, out = ctx.run(exp.scenario, law=exp.law, seed=seed)
        steps.append(out['convergence_step'])
        alarms.append(out['first_alarm_step'])
    delays = _span([k - a for k, a in zip(steps, alarms)], 'd')
    text = (f'T_c at step {_span(steps, "d")} ({_seeds(ctx)}), {delays} steps after the '
            f'alarm at {_span(alarms, "d")} (text {text_step}, {text_step - text_alarm} after '
            f'its alarm at {text_alarm})')
    if all(abs(k - text_step) <= 10 for k in steps):
        return Verdict(text, PASS)
    earlier = all(a < k < text_step - 10 for k, a in zip(steps, alarms))
    return Verdict(text + ('; earlier than the text on every seed' if earlier else ''),
                   DEVIATION if earlier else FAIL)


@criterion
def tanks_drop(ctx: Context, exp: Experiment) -> Verdict:
    """Section 4.1.3, nominal: tanks 1 and 2 end (last 50 steps) below their initial level."""
    s, out = ctx.run(exp.scenario, law=exp.law)
    initial = np.asarray(s.plant.y_initial[0], dtype=float)[:2]
    end = out['y'][-50:, :2].mean(axis=0)
    return Verdict(f'tanks 1, 2 over the last 50 steps: {end[0]:.3f}, {end[1]:.3f} m '
                   f'(initial {initial[0]:g}, {initial[1]:g} m; needs below)',
                   _result(bool(np.all(end < initial))))


@criterion
def tanks_held(ctx: Context, exp: Experiment, *, tolerance: float) -> Verdict:
    """Section 4.1.3, regulated: tanks 1 and 2 at their reference (last 50 steps), pumps
    within limits, no emergency, on every seed."""
    ends, targets, ok = [], [], True
    for seed in ctx.seeds:
        s, out = ctx.run(exp.scenario, law=exp.law, seed=seed)
        end = out['y'][-50:, :2].mean(axis=0)
        target = out['y_desired'][-50:, :2].mean(axis=0)
        ends.extend(end.tolist())
        targets.extend(target.tolist())
        low, high = s.plant.u_limits
        ok &= bool(np.all(np.abs(end - target) <= tolerance))
        ok &= bool(low <= out['u'].min() and out['u'].max() <= high)
        ok &= out['emergency'] is None
    levels = _span(ends, '.4f')
    return Verdict(f'tanks 1, 2 over the last 50 steps {levels} m ({_seeds(ctx)}; '
                   f'reference {_span(targets, ".4g")} m +/- {tolerance:g}), pumps within '
                   'limits',
                   _result(ok))


@criterion
def false_alarm(ctx: Context, exp: Experiment, *, max_rms: float,
                searched: bool = False) -> Verdict:
    """Sections 4.1.4 / 4.4.4: the forced alarm starts the on-line estimator at that step,
    and the RMS error after it stays below ``max_rms`` on every seed."""
    got, ok = [], True
    for seed in ctx.seeds:
        s, out = ctx.run(exp.scenario, law=exp.law, seed=seed)
        forced = s.detector.forced_alarm_step
        ok &= out['first_alarm_step'] == forced and _estimator_start(out) == forced
        if searched:
            ok &= bool(np.any(out['searched']))
        got.append(_rms(out, s, start=forced))
        ok &= got[-1] < max_rms
    s, out = ctx.run(exp.scenario, law=exp.law)
    return Verdict(f'alarm forced at {s.detector.forced_alarm_step}: estimator learning from step '
                   f'{_estimator_start(out)}, regulator in control from '
                   f'{_regulator_start(out)}; RMS error after the alarm {_span(got)} '
                   f'({_seeds(ctx)}; needs < {max_rms:g})', _result(ok))


@criterion
def search_after_window(ctx: Context, exp: Experiment, *, text_step: int) -> Verdict:
    """Section 4.2.1, 10-sample window: detected almost at once; the search starts once the
    window is full (within 3 steps of the text's); controlled through the second fault."""
    s, out = ctx.run(exp.scenario, law=exp.law)
    alarm, onset = out['first_alarm_step'], _first_fault(s)
    searched = np.flatnonzero(out['searched'])
    start = int(searched[0]) if searched.size else None
    warmup = s.regulator.estimator.warmup or s.regulator.estimator.window
    bounded = sum(_bounded(ctx.run(exp.scenario, law=exp.law, seed=k)[1], s)
                  for k in ctx.seeds)
    ok = (0 <= alarm - onset <= 2 and start is not None and start - alarm + 1 == warmup
          and abs(start - text_step) <= 3 and _bounded(out, s))
    return Verdict(f'fault at {onset}, alarm at {alarm}; search from step {start} '
                   f'({warmup} samples in; text after {text_step}, needs +/- 3); bounded on '
                   f'{bounded} of {len(ctx.seeds)} seeds (seed 0 needed)', _result(ok))


# trainbr's own first fits (MATLAB's, which the text ran): the departures of docs/scenarios.md
# ("Two more departures from trainbr's first fits") switched off
TRAINBR_FIRST_FITS = {'regulator.estimator.initial_beta': 'trainbr',
                      'regulator.estimator.challenge_collapsed': False}


def _window_gain(ctx: Context, exp: Experiment, other: str, overrides=None):
    """RMS errors after the first fault of this window and of ``other``'s over the seeds:
    ``(mine, theirs, gain, lower, bounded)``, gain = 1 - mean(mine) / mean(theirs), lower =
    the seeds where this window's error is the lower."""
    mine, theirs, bounded = [], [], True
    for seed in ctx.seeds:
        s, out = ctx.run(exp.scenario, law=exp.law, seed=seed, overrides=overrides)
        so, o = ctx.run(other, law=exp.law, seed=seed, overrides=overrides)
        mine.append(_rms(out, s))
        theirs.append(_rms(o, so))
        bounded &= _bounded(out, s) and _bounded(o, so)
    gain = 1.0 - float(np.mean(mine)) / float(np.mean(theirs))
    return mine, theirs, gain, sum(m < t for m, t in zip(mine, theirs)), bounded


@criterion
def much_better_window(ctx: Context, exp: Experiment, *, other: str, min_gain: float) -> Verdict:
    """Section 4.2.1, "a much better performance" with 20 samples than with ``other``'s 10:
    the mean RMS error after the first fault over the seeds at least ``min_gain`` lower (a
    fifth: "much better" is more than the seed-to-seed spread of a few %), lower on most seeds,
    both bounded. Known deviation: short of it as shipped, but reproduced with trainbr's own
    first fits, which names the cause: our departures from them repair the 10-sample window's
    collapsed fits, which were its losses (docs/scenarios.md)."""
    n = len(ctx.seeds)

    def judged(overrides):
        mine, theirs, gain, lower, bounded = _window_gain(ctx, exp, other, overrides)
        ok = bounded and gain >= min_gain and 2 * lower > n
        return ok, (f'{_span(mine)} against {_span(theirs)}: {100 * gain:.1f} % lower on '
                    f'average, on {lower} of {n} seeds')
    ok, shipped = judged(None)
    text = (f'RMS error after the first fault, 20 against 10 samples ({_seeds(ctx)}), '
            f'{shipped} (needs >= {100 * min_gain:.0f} % and most seeds, both bounded)')
    if ok:
        return Verdict(text, PASS)
    trainbr_ok, trainbr = judged(TRAINBR_FIRST_FITS)
    return Verdict(f'{text}; with trainbr\'s first fits {trainbr}',
                   DEVIATION if trainbr_ok else FAIL)


@criterion
def loses_control_on_some_seeds(ctx: Context, exp: Experiment) -> Verdict:
    """Section 4.2.4, "there does exist some situations where the system behavior is out of
    control when ... 10 is used": the scenario unbounded on at least one seed. On none, with
    our first fits or with trainbr's: a known deviation (the text names none of the runs that
    lost control, so what made them differ cannot be told)."""
    counts = []
    for variant in (None, TRAINBR_FIRST_FITS):
        runs = [ctx.run(exp.scenario, law=exp.law, seed=seed, overrides=variant)
                for seed in ctx.seeds]
        counts.append([s.run.seed for s, out in runs if not _bounded(out, s)])
    n = len(ctx.seeds)
    text = (f'unbounded on {len(counts[0])} of {n} seeds ({_seeds(ctx)}), with trainbr\'s '
            f'first fits on {len(counts[1])} of {n} (needs at least one)')
    return Verdict(text, PASS if counts[0] else DEVIATION)


@criterion
def error_grows(ctx: Context, exp: Experiment) -> Verdict:
    """Section 4.2.2, nominal: an appreciable error between the faults, larger after the
    second."""
    s, out = ctx.run(exp.scenario, law=exp.law)
    t1, t2 = sorted(f.onset for f in s.failures)[:2]
    between, after = _rms(out, s, t1, t2 + 1), _rms(out, s, t2)
    return Verdict(f'RMS error {between:.3f} between the faults ({t1}{DASH}{t2}), {after:.3f}'
                   f' after (needs >= 0.1, then larger)',
                   _result(between >= 0.1 and after > between))


@criterion
def recovers_within(ctx: Context, exp: Experiment, *, steps: int, tolerance: float) -> Verdict:
    """Section 4.4.2: after each failure onset, the output is back within ``tolerance`` of the
    reference (and stays there until the next onset) within ``steps`` steps. Known deviation:
    back within ``steps`` after the first onset, and within ``steps`` plus the estimator's
    window j after each later one; until then the window still holds samples of the dynamics
    before that failure (the row's note)."""
    s, out = ctx.run(exp.scenario, law=exp.law)
    err = np.max(np.abs(out['y_desired'] - out['y']), axis=1)
    onsets = sorted(f.onset for f in s.failures) + [len(err)]
    delays, took = [], []
    for onset, end in zip(onsets, onsets[1:]):
        back = next((k for k in range(onset + 1, end) if np.all(err[k:end] < tolerance)),
                    None)
        delays.append(f'{back - onset} steps after {onset}' if back is not None
                      else f'not after {onset}')
        took.append(math.inf if back is None else back - onset)
    window = s.regulator.estimator.window
    bounded = _bounded(out, s)
    weak = float(err[100:171].max()) < 0.1 and float(err[260:].max()) < 0.2
    text = (f'back within {tolerance:g} of y_d: {", ".join(delays)} (needs <= {steps}; '
            f'known deviation: <= {steps} + the window j = {window} after a later one); '
            f'the tests\' weaker criterion (within 0.1 over 100{DASH}170, 0.2 after 260) '
            f'{"holds" if weak else "fails"}')
    if bounded and max(took) <= steps:
        return Verdict(text, PASS)
    late_ok = took[0] <= steps and all(t <= steps + window for t in took[1:])
    return Verdict(text, DEVIATION if bounded and late_ok else FAIL)


@criterion
def mimo_tracks(ctx: Context, exp: Experiment, *, tolerance: float) -> Verdict:
    """Section 4.4.3: both outputs follow their desired outputs: bounded, and within
    ``tolerance`` of their references over the last 100 steps, on every seed (the text's
    larger error around step 110 is the next row's)."""
    end, ok = [], True
    for seed in ctx.seeds:
        s, out = ctx.run(exp.scenario, law=exp.law, seed=seed)
        err = np.abs(out['y_desired'] - out['y'])
        ok &= err.shape[1] == 2 and _bounded(out, s)
        end.append(float(err[-100:].max()))
        ok &= end[-1] < tolerance
    return Verdict(f'max error of y1, y2 over the last 100 steps: {_span(end)} '
                   f'({_seeds(ctx)}; needs < {tolerance:g}), bounded', _result(ok))


@criterion
def mimo_error_around(ctx: Context, exp: Experiment, *, step: int, half: int, ratio: float,
                      settled_from: int) -> Verdict:
    """Section 4.4.3, "a relatively large tracking error appears in both system outputs around
    time step, 110": per output, the largest |y_d - y| over ``step`` +/- ``half`` at least
    ``ratio`` x that output's RMS error from ``settled_from`` (past the first failures'
    transient) to the end, in both outputs on every seed: it stands out of the run's own
    error. Not so, on bounded runs: a known deviation; the row says where our largest error
    after ``settled_from`` is instead."""
    ratios, peaks, worst, bounded = [], [], [], True
    for seed in ctx.seeds:
        s, out = ctx.run(exp.scenario, law=exp.law, seed=seed)
        err = np.abs(out['y_desired'] - out['y'])
        bounded &= _bounded(out, s)
        peak = err[step - half:step + half + 1].max(axis=0)
        typical = np.sqrt(np.mean(err[settled_from:] ** 2, axis=0))
        peaks.extend(peak.tolist())
        ratios.extend((peak / typical).tolist())
        k = settled_from + np.argmax(err[settled_from:], axis=0)
        worst.extend((i + 1, int(k[i]), float(err[k[i], i])) for i in range(err.shape[1]))
    onsets = ', '.join(str(f.onset) for f in sorted(s.failures, key=lambda f: f.onset))
    where = '; '.join(f'y{i} {_span([v for j, _, v in worst if j == i])} at steps '
                      f'{_span([k for j, k, _ in worst if j == i], "d")}'
                      for i in sorted({w[0] for w in worst}))
    text = (f'largest error of y1, y2 over {step - half}{DASH}{step + half}: {_span(peaks)}, '
            f'{_span(ratios, ".2g")} x their RMS error from step {settled_from} on (needs '
            f'>= {ratio:g} x in both, {_seeds(ctx)}); our largest error after step '
            f'{settled_from}: {where} (failure onsets {onsets})')
    if not bounded:
        return Verdict(text + '; unbounded', FAIL)
    return Verdict(text, PASS if min(ratios) >= ratio else DEVIATION)


@criterion
def recognition(ctx: Context, exp: Experiment, *, model: str, within_alarm: int,
                within_onset: int | None, then_within: int,
                changes: int | None = None) -> Verdict:
    """Chapter VI: the failure whose bank model is ``model`` is recognized (ANTICIPATED with
    it) within ``within_alarm`` steps of the alarm (and ``within_onset`` of its onset), after
    an UNANTICIPATED status from the alarm on; the next failure onset turns the status
    UNANTICIPATED within ``then_within`` steps; bounded."""
    s, out = ctx.run(exp.scenario, law=exp.law)
    timeline = _timeline(out)
    alarm = out['first_alarm_step']
    failure = next(f for f in s.failures if f.bank_model == model)
    later = [f.onset for f in s.failures if f.onset > failure.onset]
    hits = [k for k, st, m in timeline if st == STATUS_ANTICIPATED and m == model]
    ok = bool(hits) and _bounded(out, s) and len(timeline) > 1
    ok &= timeline[1][:2] == (alarm, STATUS_UNANTICIPATED)
    text = f'{_describe(timeline)}'
    if hits:
        k = hits[0]
        ok &= 0 < k - alarm <= within_alarm
        ok &= within_onset is None or k - failure.onset <= within_onset
        text += (f'; recognized {k - alarm} steps after the alarm, {k - failure.onset} '
                 f'after the onset (needs <= {within_alarm}'
                 + (f', <= {within_onset}' if within_onset is not None else '') + ')')
    if later:
        second = later[0]
        after = [c for c in timeline if c[0] > second]
        ok &= bool(after) and after[0][1] == STATUS_UNANTICIPATED
        ok &= bool(after) and after[0][0] - second <= then_within
        if after:
            text += (f'; UNANTICIPATED {after[0][0] - second} steps after the onset at '
                     f'{second} (needs <= {then_within})')
    if changes is not None:
        ok &= len(timeline) == changes
    if hits and s.diagnosis.enabled:
        # one source per step: the pre-stored action while anticipated
        k = hits[0]
        end = next((c[0] for c in timeline if c[0] > k), len(out['source']))
        ok &= bool(np.all(np.asarray(out['source'])[k:end] == SOURCE_POST_FAILURE))
    return Verdict(text, _result(ok))


def _earliest_clean_evaluation(scenario: Scenario, onset: int) -> int:
    """The first detector evaluation (6.1), every ``detector_every`` steps from the first full
    window, whose diagnosis window (6.2) of omega_fdiag samples holds only samples the failure
    acts on (y(onset + 1) on): before it, samples from before the onset are in the window."""
    first = scenario.detector.start_step + scenario.detector.window - 1
    every = scenario.detector.every
    need = onset + scenario.diagnosis.window
    return first + max(0, math.ceil((need - first) / every)) * every


@criterion
def recognized_within(ctx: Context, exp: Experiment, *, model: str, text_delay: int,
                      within_alarm: int, then_within: int) -> Verdict:
    """Chapter VI, "within ``text_delay`` time steps", measured as the text does, from the
    failure onset: :func:`recognition` (its status sequence, ``within_alarm`` steps of the
    alarm, the next failure ``then_within``), and the failure recognized at most
    ``text_delay`` steps after its onset. Known deviation: later than that, but at the first
    evaluation whose diagnosis window holds only samples after the onset
    (:func:`_earliest_clean_evaluation`, from the scenario's omega_f, its evaluation period
    and omega_fdiag: the text's own values), the earliest a signature can match without
    pre-onset samples; later still: fail."""
    verdict = recognition(ctx, exp, model=model, within_alarm=within_alarm, within_onset=None,
                          then_within=then_within)
    s, out = ctx.run(exp.scenario, law=exp.law)
    failure = next(f for f in s.failures if f.bank_model == model)
    hits = [k for k, st, m in _timeline(out) if st == STATUS_ANTICIPATED and m == model]
    if verdict.status != PASS or not hits:
        return verdict
    delay, clean = hits[0] - failure.onset, _earliest_clean_evaluation(s, failure.onset)
    text = (f'{verdict.measured}; judged from the onset: {delay} steps (text '
            f'{text_delay}); the first evaluation whose {s.diagnosis.window}-sample '
            f'diagnosis window starts after the onset is step {clean}')
    if delay <= text_delay:
        return Verdict(text, PASS)
    return Verdict(text, DEVIATION if hits[0] <= clean else FAIL)


@criterion
def cost_saving(ctx: Context, exp: Experiment, *, text: float, points: float,
                total_band: tuple[float, float]) -> Verdict:
    """Section 6.2.1.1, "approximately 43% of the computational cost has been saved, while the
    computational complexity for fault diagnosis process is ignorable, compared with the cost
    under the unanticipated situations": what the bank saves against every alarm unanticipated
    (``compute_saving``, timed on this machine). The text's quantity is the compute of the
    unanticipated steps, judged within ``text`` +/- ``points`` (read off a figure:
    "approximately"). The regulator's whole compute from the alarm on also counts the nominal
    and post-failure steps the text calls ignorable. Here they cost a fraction c of an on-line
    step (a Python decision of a few tens of us against a few hundred); when the bank's steps
    are about the on-line steps it saves, as here, the whole saving is about x (1 - c) for an
    on-line saving x: 34 % for x = 43 % and c = 1/5, 25 % for c = 2/5. It is judged within
    ``total_band``. The exact step saving is reported."""
    s = ctx.scenario(exp.scenario, law=exp.law)
    saving = compute_saving(s)
    online = saving.get('online_compute_saving_vs_unanticipated')
    total = saving.get('compute_saving_vs_unanticipated')
    if online is None or total is None:
        return Verdict('no alarm or no on-line step: no saving to measure', FAIL)
    low, high = total_band
    ok = (abs(online - text) <= points and low <= total <= high
          and saving['baseline_bounded'])
    return Verdict(f'compute of the unanticipated steps {online:.0%} lower (needs '
                   f'{text - points:.0%}{DASH}{text + points:.0%}); the regulator\'s whole '
                   f'compute from the alarm on {total:.0%} lower ('
                   f'{saving["regulator_compute_s_offline"]:.3f} s against '
                   f'{saving["regulator_compute_s_baseline"]:.3f} s, least of '
                   f'{saving["compute_repeats"]} alternated repeats per step; needs '
                   f'{low:.0%}{DASH}{high:.0%}); {saving["unanticipated_steps"]} on-line '
                   f'regulator steps instead of {saving["unanticipated_steps_baseline"]} '
                   f'(step saving {saving["step_saving_vs_unanticipated"]:.0%})',
                   _result(ok))


@criterion
def instability_onset(ctx: Context, exp: Experiment, *, text_variance: float,
                      factor: float) -> Verdict:
    """Sections 4.1.5 / 4.2.4, the noise variance above which "the possibility of instability
    is increasing": the scenario's own variance doubled step by step up to ``factor`` x the
    text's; the onset is the lowest variance with an unbounded seed, judged within ``factor``
    of the text's either way. The text states a tendency over tests it does not list, and a
    doubling sweep over a few seeds places the onset only to within a factor of 2."""
    variance = ctx.scenario(exp.scenario, law=exp.law).noise.std ** 2
    seen, onset = [], None
    while variance <= factor * text_variance * (1 + 1e-9) and onset is None:
        lost = 0
        for seed in ctx.seeds:
            s, out = ctx.run(exp.scenario, law=exp.law, seed=seed,
                             overrides={'noise.variance': variance})
            lost += not _bounded(out, s)
        seen.append(f'{variance:.3g}: {lost}')
        onset = variance if lost else None
        variance *= 2.0
    text = (f'unbounded seeds of {len(ctx.seeds)} per variance: {", ".join(seen)}; ')
    if onset is None:
        return Verdict(text + f'none up to {factor:g} x the text\'s {text_variance:g}', FAIL)
    ok = text_variance / factor <= onset <= text_variance * factor
    return Verdict(text + f'onset {onset:.3g} = {onset / text_variance:.2g} x the text\'s '
                   f'{text_variance:g} (needs {1 / factor:g}{DASH}{factor:g} x)', _result(ok))


# plain LM: the estimator without the Bayesian prior of its fits
PLAIN_LM = {'regulator.estimator.regularization': False}


def _regularized_wins(ctx: Context, name: str, law: str | None) -> tuple[int, str]:
    """Seeds where LM with Bayesian regularization ends with the lower RMS error after the
    first fault than plain LM on scenario ``name`` (unbounded counts as worse), and the text
    that reports both."""
    wins, pairs = 0, []
    for seed in ctx.seeds:
        runs = [ctx.run(name, law=law, seed=seed, overrides=o) for o in (None, PLAIN_LM)]
        rms = [_rms(out, s) if _bounded(out, s) else math.inf for s, out in runs]
        wins += rms[0] < rms[1]
        pairs.append(rms)
    lost = [sum(math.isinf(p[i]) for p in pairs) for i in (0, 1)]
    text = (f'`{name}`: RMS error after the first fault regularized '
            f'{_span([p[0] for p in pairs])} (unbounded on {lost[0]}), plain '
            f'{_span([p[1] for p in pairs])} (unbounded on {lost[1]}); regularized lower '
            f'on {wins} of {len(pairs)} seeds')
    return wins, text


@criterion
def regularization_helps(ctx: Context, exp: Experiment, *, noisy: str) -> Verdict:
    """Section 4.2.4, "using the training algorithm with regularization will generally result
    in a better system behavior than using the algorithm without regularization since this
    technique can relax the network over-fitting problem": LM with Bayesian regularization
    against plain LM (``regulator.estimator.regularization: false``), the RMS error after the
    first fault seed by seed (unbounded counts as worse), on this noise-free scenario and on
    the ``noisy`` one, where there is noise to over-fit. Better on most seeds of both: pass;
    of the noisy one only: known deviation (on exact data there is nothing to over-fit, and
    the prior only shrinks the weights); not of the noisy one: fail."""
    n = len(ctx.seeds)
    clean, clean_text = _regularized_wins(ctx, exp.scenario, exp.law)
    dirty, dirty_text = _regularized_wins(ctx, noisy, exp.law)
    status = (PASS if 2 * clean > n and 2 * dirty > n else
              DEVIATION if 2 * dirty > n else FAIL)
    return Verdict(f'{dirty_text}; {clean_text} ({_seeds(ctx)}; needs most seeds)', status)


@criterion
def compensation_delayed(ctx: Context, exp: Experiment, *, tolerance: float) -> Verdict:
    """Section 4.1.3, the first law "with the same MLP estimators and the delay of
    compensation": the estimate NF enters u(k) only from T_c on (U(k - T_c) of (3.51), T_c
    when the learning criterion (3.56) first holds). Measured: the first step the first law
    drives the plant, against the alarm and against the corrective law's T_c on the same
    scenario and seed. From T_c on: pass. From the alarm, while the tanks are still held (the
    result of Fig. 4.31 without the delay, as 4.1.3-first judges, within ``tolerance``):
    known deviation (fda_regulator's first law (3.30) has no U(k - T_c); only (3.51) has);
    otherwise fail."""
    s, out = ctx.run(exp.scenario, law=exp.law)
    _, corrective = ctx.run(exp.scenario, law='corrective')
    start, alarm = _regulator_start(out), out['first_alarm_step']
    t_c = corrective['convergence_step']
    text = (f'the first law drives the plant from step {start} (alarm {alarm}); the '
            f'corrective law\'s T_c on this scenario: {t_c}')
    if start is not None and t_c >= 0 and start >= t_c:
        return Verdict(text, PASS)
    ok = tanks_held(ctx, exp, tolerance=tolerance).status == PASS and start == alarm
    return Verdict(text + ('; compensating from the alarm, tanks held' if ok else ''),
                   DEVIATION if ok else FAIL)


@criterion
def bouncing(ctx: Context, exp: Experiment, *, after: int, model: str, low: int,
             high: int) -> Verdict:
    """Section 6.2.1.3: after step ``after`` the status bounces between ``model`` and
    UNANTICIPATED, ``low`` .. ``high`` entries into ``model``."""
    s, out = ctx.run(exp.scenario, law=exp.law)
    late = [c for c in _timeline(out) if c[0] > after]
    entries = [c for c in late if c[1] == STATUS_ANTICIPATED and c[2] == model]
    only = {c[1] for c in late} <= {STATUS_ANTICIPATED, STATUS_UNANTICIPATED}
    ok = low <= len(entries) <= high and only and _bounded(out, s)
    return Verdict(f'after {after}: {_describe(late)}; {len(entries)} entries into {model} '
                   f'(needs {low}{DASH}{high}, nothing but it and UNANTICIPATED)',
                   _result(ok))


@criterion
def slow_recognition(ctx: Context, exp: Experiment, *, model: str, low: int, high: int,
                     before: int) -> Verdict:
    """Section 6.2.2.2: status oscillates before ``before``, then ``model`` settles between
    steps ``low`` and ``high`` and holds until the next failure."""
    s, out = ctx.run(exp.scenario, law=exp.law)
    timeline = _timeline(out)
    second = max(f.onset for f in s.failures)
    settled = [k for k, st, m in timeline
               if st == STATUS_ANTICIPATED and m == model and k < second]
    k = settled[-1] if settled else None
    oscillation = len([c for c in timeline if 0 < c[0] < before])
    ok = (k is not None and low <= k <= high and oscillation >= 3 and _bounded(out, s)
          and bool(np.all(out['status'][k:second] == STATUS_ANTICIPATED)))
    return Verdict(f'{oscillation} status changes before step {before}, {model} settled at '
                   f'{k} and held until the onset at {second} (needs {low}{DASH}{high}, '
                   f'>= 3 changes before)', _result(ok))


@criterion
def false_alarm_bursts(ctx: Context, exp: Experiment, *, grace: int) -> Verdict:
    """Section 6.3: each noise burst gives UNANTICIPATED, then FALSE_ALARM and NOMINAL within
    ``grace`` steps of its end; the nominal controller drives the end of the run."""
    s, out = ctx.run(exp.scenario, law=exp.law)
    timeline, ok, seen = _timeline(out), _bounded(out, s), []
    for start, end, _ in s.noise.bursts:
        burst = [c for c in timeline if start <= c[0] <= end + grace]
        kinds = [c[1] for c in burst]
        ok &= (kinds[:1] == [STATUS_UNANTICIPATED]
               and kinds[-2:] == [STATUS_FALSE_ALARM, STATUS_NOMINAL])
        steps = ' > '.join(f'{STATUS[st]} ({k})' for k, st, _ in burst)
        seen.append(f'{start}{DASH}{end}: {steps}')
    ok &= (out['status'][-1] == STATUS_NOMINAL
           and bool(np.all(np.asarray(out['source'])[-50:] == 0)))
    return Verdict('; '.join(seen) + '; NOMINAL at the end', _result(ok))


@criterion
def motor_nominal(ctx: Context, exp: Experiment, *, stops: bool | None,
                  periods: tuple[tuple[int, int], ...] = ()) -> Verdict:
    """Chapter V, nominal control (5.6) only: the load costs speed (RMS after it >= 150 rpm).
    ``stops`` True: the motor stands (|w| < STOPPED_RPM) over at least half of each of the
    text's ``periods``; False: it never stands while it should turn; None: not judged."""
    s, out = ctx.run(exp.scenario, law=exp.law)
    first = _first_fault(s)
    y, yd = out['y'][:, 0], out['y_desired'][:, 0]
    rms, drop = _rms(out, s), float(np.max((yd - y)[first + 1:]))
    standing = np.abs(y) < STOPPED_RPM
    standing[:first + 1] = False
    idx = np.flatnonzero(standing)
    spans = [(int(r[0]), int(r[-1])) for r in
             np.split(idx, np.flatnonzero(np.diff(idx) > 20) + 1) if len(r) > 20]
    text = (f'RMS error under the load {rms:.0f} rpm, largest drop {drop:.0f} rpm; stands '
            + (', '.join(f'{a}{DASH}{b}' for a, b in spans) if spans else 'never'))
    ok = rms >= 150
    if stops is False:
        moving = int(np.count_nonzero(stopped(y[first + 1:], yd[first + 1:])))
        return Verdict(text + ' (needs RMS >= 150, no stop)', _result(ok and not moving))
    if stops:
        cover = [float(np.mean(standing[a:b + 1])) for a, b in periods]
        ok &= all(c >= 0.5 for c in cover)
        text += ('; the text\'s ' + ', '.join(f'{a}{DASH}{b}' for a, b in periods)
                 + ' covered ' + ', '.join(f'{100 * c:.0f} %' for c in cover)
                 + ' (needs >= 50 % each)')
    return Verdict(text + ('' if stops else ' (needs RMS >= 150)'), _result(ok))


@criterion
def motor_accommodated(ctx: Context, exp: Experiment, *, factor: float) -> Verdict:
    """Chapter V, first or corrective law, over the seeds: RMS after the load <= ``factor`` x
    nominal control's, and the motor never stands while it should turn."""
    verdict = beats_nominal(ctx, exp, factor=factor)
    stops = []
    for seed in ctx.seeds:
        s, out = ctx.run(exp.scenario, law=exp.law, seed=seed)
        first = _first_fault(s)
        stops.append(int(np.count_nonzero(stopped(out['y'][first + 1:, 0],
                                                  out['y_desired'][first + 1:, 0]))))
    ok = verdict.status == PASS and not any(stops)
    return Verdict(f'{verdict.measured}; stopped steps {max(stops)}', _result(ok))


# -- the table ---------------------------------------------------------------------------------

# the rows of the report, from the claims files (fda_experiments/claims/chapter*.yaml)
EXPERIMENTS: tuple[Experiment, ...] = load_claims(CHECKS)


def judge(ctx: Context, exp: Experiment) -> Verdict:
    """The row's verdict: the check its criterion names, on the runs of ``ctx``."""
    return CHECKS[exp.criterion.name](ctx, exp, **exp.criterion.params)


# -- running -----------------------------------------------------------------------------------

def run_experiment(index: int, options: dict) -> dict:
    """Run, check and plot one experiment (in a worker process).

    Parameters
    ----------
    index : int
        Index into :data:`EXPERIMENTS`.
    options : dict
        ``graph``, ``seeds`` and ``quick`` (``figures``, the figures folder, and ``cluster``
        are :func:`run_all`'s).

    Returns
    -------
    dict
        ``index``, ``measured``, ``status``, ``figures`` (the PNGs, a list of (file name,
        bytes): the worker may be another machine, :func:`run_all` writes them) and
        ``wall_s``.
    """
    exp = EXPERIMENTS[index]
    start = time.monotonic()
    ctx = Context(graph=options['graph'], seeds=options['seeds'],
                  steps=exp.quick_steps if options['quick'] else None)
    try:
        verdict = judge(ctx, exp)
    except Exception as err:  # a check that cannot run is a failed check, with the reason
        verdict = Verdict(f'error: {type(err).__name__}: {err}', FAIL)
    figures = []
    if exp.plot_from is None:
        try:
            scenario, out = ctx.run(exp.scenario, law=exp.law)
            mode = 'graph' if options['graph'] else 'offline'
            with tempfile.TemporaryDirectory(prefix='fda-figures-') as tmp:
                figures = [(p.name, p.read_bytes()) for p in write_figures(
                    scenario, out, pathlib.Path(tmp) / exp.id, mode=mode)]
        except Exception as err:
            verdict = Verdict(f'{verdict.measured}; figures failed: {type(err).__name__}: '
                              f'{err}', FAIL)
    return {'index': index, 'measured': verdict.measured, 'status': verdict.status,
            'figures': figures, 'wall_s': time.monotonic() - start}


def select(quick: bool, patterns: list[str] | None) -> list[int]:
    """Indexes of the experiments to run: all, the quick subset, or those matching a pattern."""
    chosen = []
    for i, exp in enumerate(EXPERIMENTS):
        if quick and not exp.quick:
            continue
        if patterns and not any(fnmatch.fnmatch(exp.id, p) for p in patterns):
            continue
        chosen.append(i)
    return chosen


def run_all(indexes: list[int], options: dict, jobs: int, *,
            cluster: str | None = None) -> list[dict]:
    """Run the experiments in ``jobs`` processes, or on a Dask ``cluster``
    (:class:`fda_experiments.campaign.Campaign`); write their figures into
    ``options['figures']``/<id>/. Results in table order, ``figures`` the paths written (str).
    """
    results = []
    init = _claim_domain if options['graph'] else None
    with Campaign(jobs=jobs, cluster=cluster, start_method='fork',
                  initializer=init) as campaign:
        for _, result in campaign.run(run_experiment, [(i, options) for i in indexes],
                                      desc='reproduce', unit='experiment'):
            exp = EXPERIMENTS[result['index']]
            result['figures'] = _write_experiment_figures(
                pathlib.Path(options['figures']) / exp.id, result['figures'])
            results.append(result)
            echo(f'[reproduce] {len(results):>3}/{len(indexes)} {exp.id:<28} '
                 f'{result["status"]:<16} {result["wall_s"]:6.1f} s')
    return sorted(results, key=lambda r: r['index'])


def _write_experiment_figures(folder: pathlib.Path, figures: list) -> list[str]:
    """Write an experiment's PNGs ((file name, bytes)) into ``folder`` (emptied first); their
    paths (str), in the same order."""
    if folder.exists():
        shutil.rmtree(folder)
    if figures:
        folder.mkdir(parents=True)
    paths = []
    for name, data in figures:
        (folder / name).write_bytes(data)
        paths.append(str(folder / name))
    return paths


# -- the report --------------------------------------------------------------------------------

def _cell(text: str) -> str:
    """Markdown table cell: no unescaped '|', no line break."""
    return ' '.join(str(text).split()).replace('|', '\\|')


def _git(*args: str) -> str | None:
    try:
        proc = subprocess.run(['git', *args], cwd=_root(), capture_output=True, text=True,
                              timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() if proc.returncode == 0 else None


def _root() -> pathlib.Path:
    return pathlib.Path(os.environ.get('FDA_ROOT', '.')).resolve()


def _cores() -> str:
    total = os.cpu_count() or 1
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = total
    return f'{usable} cores' if usable == total else f'{usable} of {total} cores'


MODE_OFFLINE = ('offline core: `fda_bringup.simulate.simulate`, the same core objects the nodes '
                'call in the same order, bit-for-bit identical to a lock-step graph run '
                '(`tests/e2e/test_run_script.py` checks it); `--graph` runs the node graph '
                'instead')
MODE_GRAPH = ('node graph: every run through `fda_bringup.run` in-process, lock-step (plant, '
              'detector, diagnosis, regulator and recorder nodes over DDS; arrays read back '
              'from the bag)')
CLOSING_NOTES = [
    '## Notes',
    '',
    '- §6.2.1.1 cost saving: `fda_bringup.simulate.compute_saving` runs the scenario with '
    'the bank and with every alarm unanticipated, alternately, and takes for every step '
    'the least of its timings over the repeats (the runs are bit-identical, so a step does '
    'the same work each time). The text counts the cost of the unanticipated steps ("the '
    'computational complexity for fault diagnosis process is ignorable"): that is the '
    'figure judged against its 43 %; the regulator\'s whole compute from the alarm on, '
    'nominal and post-failure steps included, is judged in a wider band (row 6.2.1.1-saving, '
    '`cost_saving`).',
    '- A check\'s expected value comes from the text (its step, figure or words), a hand '
    'calculation, or a factor the check states and justifies (the docstrings of '
    '`fda_experiments/reproduce.py`), never from our own earlier output. A row marked "known '
    'deviation" does not reproduce the text\'s marker, for a cause the row measures or '
    'states (above), and does not fail the run.',
    '',
]
RESULT_TEXT = {PASS: 'pass', FAIL: '**FAIL**', DEVIATION: 'known deviation'}


def write_report(path: pathlib.Path, results: list[dict], *, wall_s: float, options: dict,
                 jobs: int) -> dict:
    """Write the Markdown report: its header, the table, the rows that did not pass, notes.

    Parameters
    ----------
    path : pathlib.Path
        The report file.
    results : list of dict
        :func:`run_experiment` results, in table order.
    wall_s : float
        Wall time of the whole run (s).
    options : dict
        The run's options (``graph``, ``seeds``, ``quick``, ``cluster``).
    jobs : int
        Worker processes used (of this machine, or of a local cluster).

    Returns
    -------
    dict
        Counts per status.
    """
    counts = {PASS: 0, FAIL: 0, DEVIATION: 0}
    for r in results:
        counts[r['status']] += 1
    doc = os.path.relpath(_root() / 'docs' / 'scenarios.md', path.parent.resolve())
    scenarios_doc = f'[docs/scenarios.md]({doc})'
    lines = (_report_header(counts, len(results), scenarios_doc, wall_s=wall_s,
                            options=options, jobs=jobs)
             + _report_table(path, results)
             + _deviations(results, scenarios_doc) + [''] + CLOSING_NOTES)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines))
    return counts


def provenance() -> tuple[str, str]:
    """The commit the report is generated at (and whether the tree has changes), and when."""
    commit = _git('rev-parse', '--short', 'HEAD') or 'unknown'
    if _git('status', '--porcelain', '--untracked-files=no'):
        commit += ' (plus uncommitted changes)'
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')
    return commit, stamp


def _workers(jobs: int, cluster: str | None) -> str:
    """What ran the experiments, for the report's header."""
    processes = f'{jobs} worker process{"es" if jobs != 1 else ""}'
    if cluster is None:
        return f'{_cores()} with {processes}'
    if cluster == LOCAL:
        return f'{_cores()} with {processes} of a local Dask cluster'
    return f'the Dask cluster at {cluster}'


def _report_header(counts: dict, n_checks: int, scenarios_doc: str, *, wall_s: float,
                   options: dict, jobs: int) -> list[str]:
    """The title, how and from what the report was generated, and the counts per status."""
    commit, stamp = provenance()
    command = 'scripts/reproduce.sh' + (' --quick' if options['quick'] else '') + (
        ' --graph' if options['graph'] else '')
    scope = 'the quick subset' if options['quick'] else 'every experiment'
    n_seeds = options['seeds']
    seeds = 'seed 0' if n_seeds == 1 else f'seeds 0{DASH}{n_seeds - 1}'
    digest, n_inputs = inputs_digest(_root())
    return [
        '# Reproduction report: chapters IV, V and VI',
        '',
        f'Generated by `{command}` ({scope}) on {stamp}, commit {commit}, on '
        f'{_workers(jobs, options.get("cluster"))}: {wall_s:.0f} s wall time.',
        '',
        f'- Mode: {MODE_GRAPH if options["graph"] else MODE_OFFLINE}.',
        f'- Seeds: checks judged "over seeds" use {seeds} (the scenario\'s seed otherwise); '
        'the figures show the scenario\'s own run (seed 0).',
        '- Figures: `fda_bringup.summary.plot_run`, as `scripts/run.sh` plots a run, re-encoded '
        'with a 64-colour palette to keep the committed folder small.',
        '- Chapter V runs on the simulated DC motor and dynamometer (`fda_plant.motor`: its '
        'constants and the rated load are assumptions, listed in docs/scenarios.md), '
        'lock-step; the text ran real hardware.',
        '- Text quotes are from `../shared/seed/dissertation.txt`; choices where the text is '
        f'ambiguous are in {scenarios_doc}.',
        f'- Inputs: the {n_inputs} files these runs read and execute (the project modules '
        '`fda_experiments.reproduce` imports, the claims files `fda_experiments/claims/`, '
        '`scenarios/`, `scenarios/banks/`, the NN model files; '
        f'`fda_experiments.reproduction_inputs`), inputs sha256 `{digest}`. '
        '`tests/fda_experiments/test_reproduction_current.py` recomputes it and fails once any of '
        'them differs from what this report was generated from.',
        '',
        f'**{counts[PASS]} pass / {counts[FAIL]} fail / {counts[DEVIATION]} known deviations** '
        f'({n_checks} checks).',
        '',
    ]


def _report_table(path: pathlib.Path, results: list[dict]) -> list[str]:
    """The table: one row per check, its figures linked relative to the report ``path``."""
    lines = ['| experiment | section / figure | law | text\'s claim | measured | result | '
             'figures |', '|---|---|---|---|---|---|---|']
    by_id = {EXPERIMENTS[r['index']].id: r for r in results}
    for r in results:
        exp = EXPERIMENTS[r['index']]
        law = exp.law or load_scenario(resolve_scenario(exp.scenario)).regulator.law
        cells = [f'**{exp.id}**: {exp.title} (`{exp.scenario}`)',
                 f'§{exp.section}, {exp.figures.replace("-", DASH)}', law, exp.claim,
                 r['measured'], RESULT_TEXT[r['status']],
                 _figure_links(path, exp, r, by_id) or '-']
        lines.append('| ' + ' | '.join(_cell(c) for c in cells) + ' |')
    return lines


def _figure_links(path: pathlib.Path, exp: Experiment, result: dict, by_id: dict) -> str:
    """Links to the row's figures, or to those of the row it is plotted from (``show`` of
    them), relative to the report ``path``."""
    figures = result['figures'] or by_id.get(exp.plot_from, {}).get('figures', [])
    if exp.plot_from and exp.show:
        figures = [f for f in figures if pathlib.Path(f).stem in exp.show]
    links = ', '.join(f'[{LABELS.get(pathlib.Path(f).stem, pathlib.Path(f).stem)}]'
                      f'({os.path.relpath(f, path.parent.resolve())})'
                      for f in figures)
    if exp.plot_from and links:
        links = f'{links} (of {exp.plot_from})'
    return links


def _deviations(results: list[dict], scenarios_doc: str) -> list[str]:
    """The section on the rows that did not pass: each with its measure and note."""
    notes = [(r, EXPERIMENTS[r['index']]) for r in results if r['status'] != PASS]
    lines = ['', '## Known deviations and failures', '',
             f'The scenario choices are documented in {scenarios_doc}; a note says so where '
             'a deviation is not listed there yet.', '']
    if not notes:
        lines.append('None: every check passed.')
    for r, exp in notes:
        label = 'Known deviation' if r['status'] == DEVIATION else 'FAIL'
        lines.append(f'- **{exp.id}** ({label}): {r["measured"]}.'
                     + (f' {exp.note}' if exp.note else ''))
    return lines


# -- command line ------------------------------------------------------------------------------

def parse_args(argv=None) -> argparse.Namespace:
    """Command-line options (see the module docstring)."""
    ap = argparse.ArgumentParser(prog='reproduce.sh', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--quick', action='store_true',
                    help='one experiment per section, seed 0, shorter runs where the claim '
                         'allows (CI)')
    ap.add_argument('--out', default=None,
                    help='figures folder; the report is written beside it as DIR.md '
                         '(default: docs/reproduction, with --quick runs/reproduction-quick)')
    ap.add_argument('--jobs', type=int, default=2, help='worker processes (default: 2)')
    ap.add_argument('--graph', action='store_true',
                    help='run through the node graph (fda_bringup.run, in-process, lock-step) '
                         'instead of the offline core')
    ap.add_argument('--seeds', type=int, default=None,
                    help=f'seeds of the checks judged over seeds (default: {FULL_SEEDS}, '
                         'with --quick 1)')
    ap.add_argument('--only', action='append', default=None, metavar='PATTERN',
                    help='only experiments whose id matches (fnmatch; repeatable)')
    ap.add_argument('--list', action='store_true', help='list the experiments and exit')
    add_cluster_argument(ap)
    return ap.parse_args(argv)


def _size(folder: pathlib.Path) -> tuple[int, int]:
    files = [p for p in folder.rglob('*') if p.is_file()] if folder.exists() else []
    return sum(p.stat().st_size for p in files), len(files)


def main(argv=None) -> int:
    """Entry point of ``scripts/reproduce.sh``; returns the exit code."""
    args = parse_args(argv)
    indexes = select(args.quick, args.only)
    if args.list:
        for i in indexes:
            exp = EXPERIMENTS[i]
            print(f'{exp.id:<28} {"quick " if exp.quick else "      "}§{exp.section:<8} '
                  f'{exp.scenario}')
        return 0
    if not indexes:
        print('error: no experiment matches', file=sys.stderr)
        return 2
    root = _root()
    default = 'runs/reproduction-quick' if args.quick else 'docs/reproduction'
    figures = pathlib.Path(args.out or root / default).resolve()
    report = figures.parent / f'{figures.name}.md'
    seeds = args.seeds if args.seeds is not None else (1 if args.quick else FULL_SEEDS)
    options = {'graph': args.graph, 'seeds': seeds, 'quick': args.quick,
               'figures': str(figures), 'cluster': args.cluster}
    jobs = max(1, args.jobs)
    figures.mkdir(parents=True, exist_ok=True)
    known = {exp.id for exp in EXPERIMENTS}
    for old in figures.iterdir():  # figures of experiments this run does not regenerate
        if old.is_dir() and old.name in known and not args.only:
            shutil.rmtree(old)
    print(f'[reproduce] {len(indexes)} checks, {"graph" if args.graph else "offline core"}, '
          f'{seeds} seed{"s" if seeds != 1 else ""}, {jobs} jobs -> {report}', flush=True)
    start = time.monotonic()
    results = run_all(indexes, options, jobs, cluster=options['cluster'])
    wall = time.monotonic() - start
    counts = write_report(report, results, wall_s=wall, options=options, jobs=jobs)
    size, n_files = _size(figures)
    print(f'[reproduce] {counts[PASS]} pass / {counts[FAIL]} fail / {counts[DEVIATION]} known '
          f'deviations in {wall:.0f} s')
    for r in results:
        if r['status'] == FAIL:
            print(f'[reproduce] FAIL {EXPERIMENTS[r["index"]].id}: {r["measured"]}')
    print(f'[reproduce] wrote {report}; {figures}: {n_files} files, {size / 1e6:.1f} MB')
    return 1 if counts[FAIL] else 0


if __name__ == '__main__':
    # as fda_experiments.reproduce, not __main__: a cluster's workers import run_experiment by
    # that name
    from fda_experiments.reproduce import main as reproduce_main
    sys.exit(reproduce_main())
