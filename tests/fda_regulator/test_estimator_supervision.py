"""Supervision of NF over a run: warm-up, restart on a failed test, divergence with no restart
left (the nominal fallback, latched until a fresh start), the command test."""
import math

import numpy as np
from fda_regulator.estimator_supervision import EstimatorSupervision
from fda_regulator.spec import SupervisorSpec
from fda_regulator.supervisor import RESTART_SEED_STRIDE

NOT_FINITE = 'estimator weights or output not finite'


class Net:
    def __init__(self, finite=True):
        self.ok = finite

    def finite(self):
        return self.ok


class Estimator:
    """Stands in for OnlineEstimator: estimates ``values`` in turn, records restarts."""

    seed = 11

    def __init__(self, *values, samples_seen=0):
        self.values = list(values)
        self.networks = [Net()]
        self.samples_seen = samples_seen
        self.restarts = []

    def estimate(self, u, *, jacobian=False):
        return np.array([self.values.pop(0)]), None

    def restart(self, seed, fits):
        self.restarts.append((seed, fits))


def supervision(**spec):
    return EstimatorSupervision(SupervisorSpec(**spec), warmup=3, divergence_steps=2,
                                u_limits=(-1.0, 1.0))


def test_nf_warms_up_for_warmup_samples():
    s = supervision()
    assert [s.warming_up(Estimator(samples_seen=n)) for n in range(5)] == [
        True, True, True, False, False]


def test_a_finite_estimate_passes_without_a_restart():
    s, nf = supervision(), Estimator(0.25)
    assert s.supervised_estimate(12, [0.01], nf, np.zeros(1)).tolist() == [0.25]
    assert nf.restarts == [] and s.supervisor.restarts == 0 and not s.fallen_back


def test_a_non_finite_estimate_restarts_nf_on_its_window_and_the_fresh_one_drives():
    s, nf = supervision(restart_fits=4), Estimator(math.nan, 0.5)
    assert s.supervised_estimate(12, [], nf, np.zeros(1)).tolist() == [0.5]
    assert nf.restarts == [(11 + RESTART_SEED_STRIDE, 4)]
    assert s.supervisor.restarts == 1
    assert s.supervisor.last_reason == f'{NOT_FINITE} at step 12'
    # the next restart draws seeds further on
    nf.values = [math.inf, 0.5]
    s.supervised_estimate(20, [], nf, np.zeros(1))
    assert nf.restarts[-1] == (11 + 2 * RESTART_SEED_STRIDE, 4)


def test_with_no_restart_left_nf_has_diverged_until_a_fresh_start():
    s, nf = supervision(max_restarts=0), Estimator(math.nan)
    assert s.supervised_estimate(12, [0.0], nf, np.zeros(1)) is None
    assert nf.restarts == []
    assert s.fallen_back and s.fallback_reason == f'{NOT_FINITE} at step 12'
    assert (s.fallback_step, s.diverged_step) == (12, 12)
    # a later divergence keeps the first reason and step
    s.diverge(30, 'again')
    assert (s.fallback_reason, s.fallback_step, s.diverged_step) == (
        f'{NOT_FINITE} at step 12', 12, 12)
    s.start()                    # a fresh estimator may drive; the run's divergence stays
    assert not s.fallen_back and s.diverged_step == 12


def test_a_fresh_fit_that_is_not_finite_either_diverges():
    s, nf = supervision(), Estimator(math.nan, math.nan)
    assert s.supervised_estimate(12, [], nf, np.zeros(1)) is None
    assert s.supervisor.restarts == 1 and s.fallback_step == 12 and s.diverged_step == 12


def test_non_finite_identification_errors_count_too():
    s, nf = supervision(), Estimator(0.1, 0.2)
    assert s.supervised_estimate(5, [math.nan], nf, np.zeros(1)).tolist() == [0.2]
    assert s.supervisor.restarts == 1


def test_a_command_beyond_the_limits_divergence_steps_in_a_row_restarts_nf():
    s, nf = supervision(), Estimator()
    for k, u in enumerate([2.0, 0.5, 2.0]):
        s.check_command(k, np.array([u]), nf)
    assert nf.restarts == []
    s.check_command(3, np.array([-1.5]), nf)
    assert len(nf.restarts) == 1
    assert s.supervisor.last_reason == '|u| beyond the actuator limits for 2 steps at step 3'
