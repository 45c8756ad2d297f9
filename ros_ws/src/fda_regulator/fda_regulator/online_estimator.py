"""NF, the on-line estimator of the failure dynamics (section 3.2.1; the LM window of 4.2).

From the first alarm on, NF is trained every step on fy(k) = y(k) - N^y(k), the part of y(k)
the nominal model does not explain, with the inputs of step k-1; the regulator then asks it
for nfy(k+1) at a candidate u(k), and its derivative in u(k) for the gradient search. One
network per controlled output (input i steering output i), or one shared network whose output
layer has a neuron per controlled output; each trained by back-propagation
(:class:`~fda_regulator.estimator.OnlineMlp`) or by LM with Bayesian regularization on a
time-shifting window (:class:`~fda_regulator.lmbr.WindowEstimator`).
"""
from __future__ import annotations

import numpy as np
from fda_core.input_map import InputMap

from .estimator import OnlineMlp
from .lmbr import LmbrOptions, WindowEstimator
from .supervisor import PatternWindow


class BlockAverage:
    """Chapter V: the training target is the mean of fy over every ``size`` steps, which
    quiets the measurement noise. A block's mean is the target until the next block is full
    ("computed ... every 10 time steps"); before the first block is full, the mean of the
    samples so far."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.reset()

    def reset(self) -> None:
        self._block: list = []     # fy samples of the current block
        self._target = None        # the last block's mean fy
        self._first = True         # the first block is not full yet: the mean so far

    def update(self, fy: np.ndarray) -> np.ndarray:
        """Take fy(k), shape (n_c,); the training target of step k, shape (n_c,)."""
        block = self._block
        block.append(fy)
        full = len(block) == self.size
        if self._first or full:
            self._target = np.mean(block, axis=0)
        if full:
            self._block = []
            self._first = False
        return self._target


class OnlineEstimator:
    """The networks of NF, their training and their estimates.

    Parameters
    ----------
    spec : fda_regulator.spec.EstimatorSpec
        Network type, layers, inputs and training settings.
    n_controlled : int
        n_c, the controlled outputs.
    n_inputs : int
        n_u, the plant inputs.
    seed : int
        Network i of a start is seeded ``seed + i``.
    error_limit : float
        Back-propagation: the bound of the error a step back-propagates (output units).

    Attributes
    ----------
    networks : list or None
        One network per controlled output, or one shared; None while NF does not run.
    inputs : list of InputMap
        Each network's inputs over the regulator's history: at offset 0 for nfy(k+1), u(k)
        the candidate; at offset 1 to train on the pattern of step k-1.
    patterns : list of PatternWindow
        Back-propagation: each network's recent patterns, for a restart on the window.
    start_step, first_start_step : int
        The step of the last (re)start and of the first one (-1: none yet).
    samples_seen : int
        Samples trained on since the last start.
    last_target : ndarray or None
        The target of the last :meth:`train`, fy(k) or its block mean, shape (n_c,): less the
        errors it returned, NF's estimate of it before the update.
    """

    def __init__(self, spec, *, n_controlled: int, n_inputs: int, seed: int,
                 error_limit: float) -> None:
        self.spec = spec
        self.n_inputs = n_inputs
        self.seed = seed
        self.error_limit = error_limit
        self.n_networks = 1 if spec.shared else n_controlled
        self.inputs = [InputMap(group, n_inputs) for group in spec.inputs]
        self.target = BlockAverage(spec.target_average)
        self.networks: list | None = None
        self.patterns: list = []
        self.start_step = -1
        self.first_start_step = -1
        self.samples_seen = 0
        self.last_target = None    # the target of the last training step, shape (n_c,)
        self._zero_jacobian = np.zeros((n_controlled, n_inputs))

    @property
    def running(self) -> bool:
        return self.networks is not None

    def new_networks(self, seed: int) -> list:
        """Fresh networks, network i seeded by ``seed + i``."""
        spec = self.spec
        if spec.type == 'lmbr':
            options = LmbrOptions(max_iterations=spec.max_iterations,
                                  regularization=spec.regularization,
                                  min_gradient=spec.min_gradient,
                                  objective_tolerance=spec.objective_tolerance,
                                  damping=spec.damping,
                                  initial_beta=spec.initial_beta,
                                  challenge_collapsed=spec.challenge_collapsed)
            # fitted from its first sample on (the window fills while it learns); it drives
            # u(k) once ``warmup`` samples are in
            return [WindowEstimator(layers=spec.layers, window=spec.window, seed=seed + i,
                                    options=options, min_samples=1)
                    for i in range(self.n_networks)]
        # An error beyond twice the output bound says nothing about a failure the plant
        # survives, and back-propagated it overflows the weights: the step is clipped there.
        return [OnlineMlp(layers=spec.layers, learning_rate=spec.learning_rate,
                          steps_per_sample=spec.steps_per_sample, seed=seed + i,
                          activation=spec.activation, error_limit=self.error_limit)
                for i in range(self.n_networks)]

    def start(self, step: int) -> None:
        """Fresh networks at ``step`` (the first alarm, a new unanticipated episode)."""
        self.networks = self.new_networks(self.seed)
        self.patterns = ([PatternWindow(self.spec.window) for _ in self.networks]
                         if self.spec.type == 'backprop' else [])
        self.start_step = step
        self.target.reset()
        if self.first_start_step < 0:
            self.first_start_step = step
        self.samples_seen = 0

    def stop(self) -> None:
        """Drop the networks: a fresh start on the next unanticipated step."""
        self.networks = None

    def begin(self, k: int, sampler) -> None:
        """Bind every network's inputs to step ``k`` of the history ``sampler`` (offset 0),
        before :meth:`estimate` is asked at candidate inputs u(k)."""
        for inputs in self.inputs:
            inputs.begin(k, sampler)

    def train(self, k: int, fy: np.ndarray, sampler, u_previous: np.ndarray) -> list:
        """One training step on fy(k), shape (n_c,), the failure output that entered y(k),
        with the inputs of step k-1: ``sampler`` the history at offset 1 and ``u_previous``
        u(k-1), shape (n_u,). Returns e(k) = target - nfy per controlled output, from the
        networks before this update."""
        spec = self.spec
        if spec.target_average > 1:
            fy = self.target.update(fy)
        self.last_target = fy
        errors = []
        for i, net in enumerate(self.networks):
            inputs = self.inputs[i]
            inputs.begin(k - 1, sampler)
            x = inputs.values(u_previous)   # u(k-1): the u(k) of that pattern
            target = fy if spec.shared else fy[i:i + 1]
            if isinstance(net, WindowEstimator):
                errors.extend((target - net.predict(x)).tolist())
                net.add(x, target)
                if net.ready:
                    net.fit()
            else:
                errors.extend(net.train(x, target).tolist())
                self.patterns[i].add(x, target)
        self.samples_seen += 1
        return errors

    def estimate(self, u: np.ndarray, *, jacobian: bool = False):
        """nfy(k+1) at the candidate u(k) (shape (n_u,)) for the controlled outputs, shape
        (n_c,), and its derivative d nfy / d u(k), shape (n_c, n_u), if asked (else None).
        Needs :meth:`begin` for step k."""
        if len(self.networks) == 1:  # the common case, without the stacking below
            net, inputs = self.networks[0], self.inputs[0]
            x = inputs.values(u)
            if not jacobian:
                return net.predict(x), None
            if not inputs.depends_on_u:
                return net.predict(x), self._zero_jacobian
            out, dx = net.input_jacobian(x)
            return out, dx @ inputs.u_jacobian(u)
        values, jacs = [], []
        for net, inputs in zip(self.networks, self.inputs):
            x = inputs.values(u)
            if jacobian and inputs.depends_on_u:
                out, dx = net.input_jacobian(x)
                jacs.append(dx @ inputs.u_jacobian(u))
            else:
                out = net.predict(x)
                jacs.append(np.zeros((out.shape[0], self.n_inputs)))
            values.append(out)
        return np.concatenate(values), np.vstack(jacs) if jacobian else None

    def restart(self, seed: int, fits: int) -> None:
        """Replace the networks by fresh ones seeded ``seed + i``, fitted at once ``fits``
        times on the recent window (LM: the window the network kept; back-propagation:
        :attr:`patterns`, which go on filling), so a restart needs no fresh warm-up."""
        fresh = self.new_networks(seed)
        for i, net in enumerate(fresh):
            if isinstance(net, WindowEstimator):
                xs, ts = self.networks[i].samples()
                for x, t in zip(xs.copy(), ts.copy()):
                    net.add(x, t)
                for _ in range(fits):
                    net.fit()
            else:
                for _ in range(fits):
                    for x, t in self.patterns[i]:
                        net.train(x, t)
        self.networks = fresh


def warm_up_code(spec) -> None:
    """Exercise the estimator's code once at start-up on a throwaway network (its own seed,
    nothing kept): the first use in a process costs about 10 ms (lazy imports, first calls),
    which in real time would land on the step of the alarm, when it matters most."""
    x = np.zeros(spec.layers[0])
    target = np.zeros(spec.layers[-1])
    if spec.type == 'lmbr':
        net = WindowEstimator(layers=spec.layers, window=2, seed=0, min_samples=1)
        net.add(x, target)
        net.fit()
    else:
        net = OnlineMlp(layers=spec.layers, learning_rate=spec.learning_rate,
                        steps_per_sample=1, seed=0, activation=spec.activation)
        net.train(x, target)
    net.predict(x)
