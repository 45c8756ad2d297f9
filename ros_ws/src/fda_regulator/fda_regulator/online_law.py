"""The control laws of the on-line regulator (SOURCE_REGULATOR of Fig. 3.2), which act on the
estimate nfy(k+1) of the on-line estimator NF:

- 'first': the first control law (3.30), the nominal model inverted at the sliding-surface
  target less nfy(k+1) (case 1);
- 'corrective': u1 + u2 of (3.51), u1 the nominal controller's command and u2 the
  sliding-mode input of :class:`~fda_regulator.laws.CorrectiveLaw`, (3.51)-(3.56) (case 1);
- 'search': u(k) searched through the nominal model plus NF until (3.8)/(3.9) holds, the
  gradient search (3.10)-(3.15) (cases 2-4, steps 8-9 at the end of chapter III);
- 'tde', 'adrc': the same inversions with the lumped-disturbance estimate d_hat(k) of
  :mod:`~fda_regulator.disturbance` in place of nfy(k+1) (:meth:`OnlineLaw.cancel`);
- 'nf_tde': NF's estimate plus the filtered time-delay estimate of what NF misses, (D.3) of
  :class:`~fda_regulator.disturbance.ResidualCorrection` (:meth:`OnlineLaw.combined`).
"""
from __future__ import annotations

import numpy as np
from fda_core.sliding import first_law_target

from .laws import CorrectiveLaw, CorrectiveParams
from .online_estimator import OnlineEstimator
from .search import search_control
from .spec import RegulatorSetup


class OnlineLaw:
    """u(k) of the law ``regulator.law`` from NF's estimate, one output channel per input.

    Parameters
    ----------
    setup : RegulatorSetup
        The law, a and dt of the sliding surface, the corrective and search settings, the
        actuator limits.
    nominal : NominalController or NnNominalController
        The regulator's nominal controller.
    nominal_model : AnalyticNominalModel or NnNominalModel
        N^y(k+1) and its u-derivative; ``begin`` for step k is called by the regulator.
    controlled : list of int
        The controlled outputs.
    n_outputs : int
        n_y of the plant.

    Attributes
    ----------
    corrective : list of CorrectiveLaw or None
        Law 'corrective': the law of each controlled output while NF runs.
    """

    def __init__(self, setup: RegulatorSetup, *, nominal, nominal_model, controlled: list,
                 n_outputs: int) -> None:
        self.law = setup.regulator.law
        self.a = setup.regulator.nominal.a
        self.dt = setup.plant.dt
        self.corrective_spec = setup.regulator.corrective
        self.search_spec = setup.regulator.search
        self.u_limits = setup.plant.u_limits
        self.nominal = nominal
        self.nominal_model = nominal_model
        self.controlled = controlled
        self.n_outputs = n_outputs
        self.corrective: list | None = None
        # laws 'tde', 'adrc': an analytic F + G u is inverted exactly, an NN N^y by the search
        self.inversion = 'direct' if setup.regulator.nominal.model == 'analytic' else 'search'

    def start(self, y: np.ndarray) -> None:
        """NF starts at y(k) (shape (n_y,)): law 'corrective' starts a fresh law per output."""
        if self.law != 'corrective':
            return
        c = self.corrective_spec
        self.corrective = []
        for channel in self.controlled:
            # Section 4.1.3: the failure can at most drain the tank, so the level bounds it.
            eta0 = (self.a + 1.0 / self.dt) * abs(y[channel]) if c.eta0_from_output \
                else c.eta0
            params = CorrectiveParams(eta0=eta0, epsilon=c.epsilon, delta=c.delta,
                                      window=c.window, d_estimate=c.d_estimate,
                                      d_low=c.d_range[0], d_high=c.d_range[1])
            self.corrective.append(CorrectiveLaw(params, a=self.a, dt=self.dt))

    def stop(self) -> None:
        """NF stops: the corrective laws go with it."""
        self.corrective = None

    def command(self, k: int, y, yd, yd_next, surface, *, u_nominal: np.ndarray,
                held_estimate: np.ndarray, errors: list, estimator: OnlineEstimator,
                u_held: np.ndarray, decision) -> np.ndarray:
        """u(k), shape (n_u,), from y(k), y_d(k), y_d(k+1) (shape (n_y,)), S(k) per
        controlled output, the nominal controller's ``u_nominal``, NF's ``held_estimate``
        nfy(k+1) at ``u_held`` = u(k-1) (shape (n_c,)), e(k) = ``errors`` ([] when NF trained
        on nothing), and ``estimator`` for the search. Reports the estimate and the law's
        state in ``decision``."""
        if self.law == 'search':
            return self._search(k, y, yd, yd_next, surface, u_nominal, held_estimate,
                                estimator, u_held, decision)
        estimates = held_estimate.tolist()
        decision.estimator_output = estimates
        free, gain = self.nominal_model.free_gain
        if self.law == 'first':  # (3.30), with the first-law target whatever the nominal law
            targets = self.nominal.targets(yd_next, yd, law='sliding')
            return self.nominal.solve(targets - free[self.controlled] - np.array(estimates),
                                      gain)
        return self._corrective_command(k, y, yd, surface, u_nominal, errors, estimates, gain,
                                        decision)

    def cancel(self, k: int, y, yd, yd_next, surface, *, estimate: np.ndarray,
               u_nominal: np.ndarray, u_held: np.ndarray, decision) -> np.ndarray:
        """u(k), shape (n_u,), of laws 'tde' and 'adrc': the nominal model inverted with the
        disturbance estimate d_hat(k) (shape (n_c,)) on top, N^y(k+1) + d_hat(k) = target.
        An analytic, linear-in-control model (cases 1 and 2) is inverted exactly at the
        nominal controller's own target (y_d(k+1) for the deadbeat (4.3), Desire(k) of (3.10)
        for the sliding (4.9), (5.6)); an NN model (cases 3, 4) by the gradient search
        (3.10)-(3.15) at Desire(k), d_hat constant in u(k) (no Jacobian of its own), from the
        compensated start."""
        decision.estimator_output = estimate.tolist()
        if self.inversion == 'direct':
            free, gain = self.nominal_model.free_gain
            targets = self.nominal.targets(yd_next, yd)
            return self.nominal.solve(targets - free[self.controlled] - estimate, gain)
        return self._search(k, y, yd, yd_next, surface, u_nominal, estimate,
                            _ConstantEstimate(estimate, u_held.shape[0]), u_held, decision)

    def combined(self, k: int, y, yd, yd_next, surface, *, u_nominal: np.ndarray,
                 held_estimate: np.ndarray, correction: np.ndarray, noisy: bool,
                 estimator: OnlineEstimator, u_held: np.ndarray, decision) -> np.ndarray:
        """u(k), shape (n_u,), of law 'nf_tde': the inversions of :meth:`cancel` with
        d_hat(k) = NF(k+1) + s of (D.5), s = ``correction`` (shape (n_c,)). NF
        without u(k) among its inputs on an analytic model: d_hat at ``held_estimate``, inverted
        exactly, at the nominal controller's target, or when ``noisy`` (the noise dominates,
        r > q) at the first law's Desire(k) of (3.10), whose error pole 1 / (1 + a dt) does
        not chase every noisy sample as the deadbeat (4.3) does; else the search through
        N^y + NF + s at Desire(k), NF's Jacobian its own."""
        if self.exact(estimator):
            estimate = held_estimate + correction
            if not noisy:
                return self.cancel(k, y, yd, yd_next, surface, estimate=estimate,
                                   u_nominal=u_nominal, u_held=u_held, decision=decision)
            decision.estimator_output = estimate.tolist()
            free, gain = self.nominal_model.free_gain
            targets = self.nominal.targets(yd_next, yd, law='sliding')
            return self.nominal.solve(targets - free[self.controlled] - estimate, gain)
        return self._search(k, y, yd, yd_next, surface, u_nominal, held_estimate + correction,
                            _ShiftedEstimate(estimator, correction), u_held, decision)

    def exact(self, estimator: OnlineEstimator) -> bool:
        """Law 'nf_tde' inverts exactly: an analytic model and NF without u(k) among its
        inputs (case 1); else by the search."""
        return self.inversion == 'direct' and not any(m.depends_on_u for m in estimator.inputs)

    def _corrective_command(self, k, y, yd, surface, u_nominal, errors, estimates, gain,
                            decision) -> np.ndarray:
        """u(k) = u1 + u2 of (3.51): u1 the nominal controller's ``u_nominal`` (changed in
        place), u2 the corrective input of each output's law, updated first on e(k)."""
        u = u_nominal  # u1
        g = gain[self.controlled]
        for i, (law, c) in enumerate(zip(self.corrective, self.controlled)):
            if errors:
                law.observe(k, surface=surface[i], tracking_error=yd[c] - y[c],
                            identification_error=errors[i])
            # u2 of (3.51); input i drives controlled output i (the models' diagonal G)
            u[i] += law.corrective_input(surface=surface[i], estimate=estimates[i],
                                         gain_g=g[i, i])
        decision.boundary_layer = [law.boundary_layer for law in self.corrective]
        decision.convergence_step = self.corrective[0].convergence_step
        decision.converged = decision.convergence_step >= 0
        return u

    def _search(self, k, y, yd, yd_next, surface, u_nominal, held_estimate, estimator,
                u_held, decision) -> np.ndarray:
        """Steps 8-9: search u(k) until (3.8)/(3.9) holds, u converges or the limit is hit.
        ``held_estimate``: nfy(k+1) at u(k-1), shape (n_c,)."""
        controlled = self.controlled
        gain = self.a + 1.0 / self.dt
        desire = np.array([first_law_target(y_desired_next=yd_next[c], y_desired=yd[c],
                                            y=y[c], a=self.a, dt=self.dt)
                           for c in controlled])                        # (3.10)
        band = np.abs(np.asarray(surface)) / gain
        model = self.nominal_model
        estimate = estimator.estimate
        everything = controlled == list(range(self.n_outputs))

        tried = []   # (u, nfy) of every candidate: the one kept is reported without recomputing

        def predict(u):
            n_hat, dn = model.predict(u)
            nfy, dnf = estimate(u, jacobian=True)
            tried.append((u, nfy))
            if everything:
                return n_hat + nfy, dn + dnf                            # (3.14), (3.15)
            return n_hat[controlled] + nfy, dn[controlled] + dnf

        spec = self.search_spec
        if spec.start == 'compensated':
            # the nominal controller aimed at Desire(k) - nfy(k+1), nfy taken at u(k-1): the
            # case-1 law (3.30) as a starting point; the search corrects for nfy's u-dependence
            u0 = self.nominal.command_for(desire - held_estimate,
                                          free_gain=getattr(model, 'free_gain', None))
        elif spec.start == 'nominal':
            u0 = u_nominal
        else:
            u0 = u_held
        result = search_control(predict, u0, desire=desire, band=band, spec=spec,
                                u_limits=self.u_limits)
        # result.u is one of the arrays the search passed to predict (search_control)
        estimates = next(nfy for u, nfy in reversed(tried) if u is result.u)
        decision.estimator_output = estimates.tolist()
        decision.search_iterations = result.iterations
        decision.inequality_held = result.held
        return result.u


class _ConstantEstimate:
    """A failure estimate that does not depend on u(k), in the shape of
    :meth:`OnlineEstimator.estimate` for the search: d_hat (shape (n_c,)) and a zero
    Jacobian (shape (n_c, n_u))."""

    def __init__(self, value: np.ndarray, n_inputs: int) -> None:
        self.value = value
        self.jacobian = np.zeros((value.shape[0], n_inputs))

    def estimate(self, u: np.ndarray, *, jacobian: bool = False):
        return self.value, self.jacobian if jacobian else None


class _ShiftedEstimate:
    """NF's estimate plus a constant s (shape (n_c,)), in the shape of
    :meth:`OnlineEstimator.estimate` for the search: NF(u) + s and NF's own Jacobian."""

    def __init__(self, estimator: OnlineEstimator, shift: np.ndarray) -> None:
        self.estimator = estimator
        self.shift = shift

    def estimate(self, u: np.ndarray, *, jacobian: bool = False):
        value, jac = self.estimator.estimate(u, jacobian=jacobian)
        return value + self.shift, jac
