import pytest
from fda_core.sliding import first_law_target, sliding_surface
from fda_regulator.laws import CorrectiveLaw, CorrectiveParams, sat

A, DT = 10.0, 0.01


def test_sliding_surface_4_4():
    s = sliding_surface(y_desired=0.5, y_desired_prev=0.4, y=0.45, y_prev=0.42, a=A, dt=DT)
    assert s == pytest.approx((0.5 - 0.4) / DT - (0.45 - 0.42) / DT + A * (0.5 - 0.45))


def test_first_law_target_zeroes_the_next_surface():
    yd_next, yd, y = 0.31, 0.3, 0.27
    target = first_law_target(y_desired_next=yd_next, y_desired=yd, y=y, a=A, dt=DT)
    s_next = sliding_surface(y_desired=yd_next, y_desired_prev=yd, y=target, y_prev=y, a=A,
                             dt=DT)
    assert s_next == pytest.approx(0.0, abs=1e-9)
    # e(k+1) = e(k) / (1 + a dt): the error decays, it is not cancelled at once
    assert yd_next - target == pytest.approx((yd - y) / (1 + A * DT))


@pytest.mark.parametrize('x, expected', [(2.0, 1.0), (-3.0, -1.0), (0.25, 0.25), (1.0, 1.0)])
def test_sat(x, expected):
    assert sat(x) == expected


def params(**kw):
    base = dict(eta0=0.5, epsilon=0.01, delta=1e-3, window=3, d_estimate='analytic',
                d_low=10.0, d_high=220.0)
    base.update(kw)
    return CorrectiveParams(**base)


def test_tc_is_set_once_when_omega_first_drops_below_delta():
    law = CorrectiveLaw(params(), a=A, dt=DT)
    errors = [0.5, 0.4, 0.3, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.5, 0.5, 0.5]
    for k, err in enumerate(errors):
        law.observe(k, surface=0.0, tracking_error=0.0, identification_error=err)
        if k == 5:  # windows [0.5, 0.4, 0.3] vs [0.01]*3: Omega large
            assert law.convergence_step == -1 and law.eta == 0.5
        if k == 8:  # two quiet windows: Omega = 0 <= delta
            assert law.convergence_step == 8
            assert law.eta == pytest.approx((A + 1 / DT) * 0.01)  # sup |D * error| over L
    assert law.convergence_step == 8  # not moved by the later change
    assert law.boundary_layer == pytest.approx(law.eta + 0.01)
    assert law.gain == pytest.approx(law.eta + 0.02)


def test_corrective_input_3_51_and_delayed_compensation():
    law = CorrectiveLaw(params(), a=A, dt=DT)
    d, g = A + 1 / DT, 0.01
    u2 = law.corrective_input(surface=10.0, estimate=0.2, gain_g=g)
    assert u2 == pytest.approx((0.5 + 0.02) / (d * g))  # sat = 1; no NF before T_c
    law.convergence_step = 5
    u2 = law.corrective_input(surface=0.1, estimate=0.2, gain_g=g)
    assert u2 == pytest.approx((0.52) / (d * g) * (0.1 / 0.51) - 0.2 / g)


def test_finite_difference_d_is_guarded():
    law = CorrectiveLaw(params(d_estimate='finite_difference'), a=A, dt=DT)
    law.observe(0, surface=1.0, tracking_error=0.1, identification_error=0.0)
    law.observe(1, surface=1.0, tracking_error=0.1, identification_error=0.0)  # 0/0
    assert law.d == A + 1 / DT
    law.observe(2, surface=1e6, tracking_error=0.1 + 1e-9, identification_error=0.0)
    assert law.d == 220.0  # clipped
    law.observe(3, surface=1e6 + 5.0, tracking_error=0.2 + 1e-9, identification_error=0.0)
    assert law.d == pytest.approx(50.0)
