import math

import pytest
from fda_core.errors import ExpressionError
from fda_core.expr import compile_expression


def sampler(y, u):
    """y, u: lists indexed by lag (y[0] = y(k)), one channel."""
    return lambda kind, channel, lag: (y if kind == 'y' else u)[lag]


@pytest.mark.parametrize('source, y, u, k, expected', [
    ('0.5*sin(y(k)*y(k-1))', [0.3, -0.2], [0.0], 7, 0.5 * math.sin(0.3 * -0.2)),
    ('0.5*y(k)*y(k-1)', [2.0, 3.0], [0.0], 0, 3.0),
    ('y(k)**2 - u(k-1)', [3.0], [0.0, 1.5], 0, 7.5),
    ('k/100 + pi', [0.0], [0.0], 50, 0.5 + math.pi),
    ('-abs(y1(k)) + max(1, 2, 3)', [-4.0], [0.0], 0, -1.0),
    ('1 if k >= 10 else 0', [0.0], [0.0], 12, 1.0),
    ('(k > 5) * 2', [0.0], [0.0], 3, 0.0),
    ('sqrt(exp(2)) - e', [0.0], [0.0], 0, 0.0),
])
def test_evaluates_like_the_formula(source, y, u, k, expected):
    expr = compile_expression(source)
    assert expr(k, sampler(y, u)) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_reports_history_needed():
    expr = compile_expression('y(k-3) + u(k-1) + y2(k)')
    assert expr.max_lag == {'y': 3, 'u': 1}
    assert expr.channels == {'y': 1, 'u': 0}


@pytest.mark.parametrize('source, why', [
    ("__import__('os')", 'unknown function'),
    ("__import__('os').system('true')", 'only plain calls'),
    ('().__class__', 'Attribute'),
    ('y.__class__', 'Attribute'),
    ('open("/etc/passwd")', 'unknown function'),
    ('[1, 2]', 'List'),
    ('lambda: 1', 'Lambda'),
    ('x + 1', "unknown name 'x'"),
    ('y(k+1)', 'k-<integer>'),
    ('y(k-1.5)', 'k-<integer>'),
    ('y(3)', 'k-<integer>'),
    ('y(k-5000)', 'lag must be'),
    ("'text'", 'not a number'),
    ('sin(x=1)', 'only plain calls'),
    ('y(k', 'not a valid expression'),
    ('', 'not a valid expression'),
    ('1 < k < 3', 'Compare'),
    ('1' * 3000, 'longer than'),
    ('-' * 1000 + '1', 'syntax nodes'),
    ('+'.join(['1'] * 999), 'syntax nodes'),
    ('1' * 400, 'too large'),
    ('min(3)', 'takes 2 to 64 argument'),
    ('atan2(1)', 'takes 2 argument'),
    ('sin()', 'takes 1 argument'),
])
def test_rejects_what_is_not_math(source, why):
    with pytest.raises(ExpressionError, match=why.replace('(', r'\(').replace('[', r'\[')):
        compile_expression(source)


@pytest.mark.parametrize('value', [None, [1], {'a': 1}, True])
def test_rejects_non_strings(value):
    with pytest.raises(ExpressionError, match='expected a math expression'):
        compile_expression(value)


def test_huge_power_is_an_error_not_a_hang():
    # a constant power is computed (and refused) when the file is loaded
    with pytest.raises(ExpressionError, match='exponent'):
        compile_expression('9**9**9')
    # one over a signal when it is evaluated
    expr = compile_expression('y(k)**9**9')
    with pytest.raises(ExpressionError, match='exponent'):
        expr(0, sampler([2.0], [0.0]))


@pytest.mark.parametrize('source, why', [
    ('1/0', 'division by zero'), ('log(-1)', 'math domain error'),
    ('sin(k) + 1e308*10', 'not finite'), ('10**10**10', 'exponent larger than 1000'),
])
def test_constant_parts_are_computed_when_loaded(source, why):
    with pytest.raises(ExpressionError, match=why):
        compile_expression(source)


def test_domain_error_is_reported_with_step():
    expr = compile_expression('log(y(k))')
    with pytest.raises(ExpressionError, match='k=4'):
        expr(4, sampler([-1.0], [0.0]))


def test_signals_can_be_forbidden():
    with pytest.raises(ExpressionError, match='not available here'):
        compile_expression('y(k)', allow_signals=False)
