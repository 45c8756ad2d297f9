"""Safe math expressions over the plant's past outputs, inputs and the step index.

A scenario writes failure dynamics the way the text does, e.g. ``0.5*sin(y(k)*y(k-1))``.
The expression is parsed with :mod:`ast` and only a whitelist of nodes is accepted: numbers,
arithmetic, comparisons, a fixed set of math functions and constants, the step index ``k`` and
signal samples ``y(k-i)``, ``u(k-i)`` (``y1(k)``, ``u2(k-1)`` ... for several channels) with a
literal non-negative lag. Nothing is ever passed to eval/exec: the tree is turned into closures.
"""
from __future__ import annotations

import ast
import math
import operator
import re
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

from .errors import ExpressionError

MAX_LENGTH = 2000
MAX_LAG = 1000

FUNCTIONS: Mapping[str, Callable[..., float]] = {
    'sin': math.sin, 'cos': math.cos, 'tan': math.tan, 'asin': math.asin, 'acos': math.acos,
    'atan': math.atan, 'atan2': math.atan2, 'sinh': math.sinh, 'cosh': math.cosh,
    'tanh': math.tanh, 'exp': math.exp, 'log': math.log, 'sqrt': math.sqrt, 'abs': abs,
    'min': min, 'max': max, 'sign': lambda x: float((x > 0) - (x < 0)),
    'step': lambda x: 1.0 if x >= 0 else 0.0,
}
# Number of arguments each function takes: (least, most); checked when the file is loaded.
ARITY: Mapping[str, tuple] = {name: (1, 1) for name in FUNCTIONS}
ARITY = {**ARITY, 'atan2': (2, 2), 'min': (2, 64), 'max': (2, 64)}
MAX_NODES = 500     # syntax-tree size limit (the parser and our builder recurse)
CONSTANTS: Mapping[str, float] = {'pi': math.pi, 'e': math.e}
_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow, ast.Mod: operator.mod}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_COMPARE = {ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge}
_SIGNAL = re.compile(r'^(y|u)([1-9][0-9]?)?$')

Sample = Callable[[str, int, int], float]
"""``sample(kind, channel, lag)``: value of signal ``kind`` ('y' or 'u'), channel, at k - lag."""


@dataclass(frozen=True)
class Expression:
    """A compiled expression; call it with the step index and a sample accessor."""

    source: str
    max_lag: dict  # {'y': int, 'u': int}: the longest history each signal needs (-1: unused)
    min_lag: dict  # {'y': int, 'u': int}: the most recent sample each signal uses (-1: unused)
    channels: dict  # {'y': int, 'u': int}: highest channel index referenced, 0-based (-1: unused)
    _fn: Callable[[int, Sample], float]

    def __call__(self, k: int, sample: Sample) -> float:
        try:
            return float(self._fn(k, sample))
        except (ArithmeticError, ValueError, TypeError) as err:
            # math domain error, 0-division, overflow: the plant leaves the model's domain.
            raise ExpressionError(f'{self.source!r} at k={k}: {err}') from err


def compile_expression(source: object, *, allow_signals: bool = True) -> Expression:
    """Parse and check ``source``; raise :class:`ExpressionError` naming what is not allowed.

    Parameters
    ----------
    source
        The expression text (a bare number is accepted as its text).
    allow_signals
        Whether signal samples ``y(k-i)``, ``u(k-i)`` may appear; if not, only ``k``.
    """
    text = _expression_text(source)
    tree = _parse(text)
    builder = _ClosureBuilder(text, allow_signals)
    fn = builder.build(tree)
    return Expression(source=text, max_lag=builder.max_lag, min_lag=builder.min_lag,
                      channels=builder.channels, _fn=fn)


def _expression_text(source: object) -> str:
    """The text of ``source``, checked to be a string or number of at most MAX_LENGTH chars."""
    if isinstance(source, bool) or not isinstance(source, (str, int, float)):
        raise ExpressionError(f'expected a math expression string, got {type(source).__name__}')
    text = str(source)
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f'expression longer than {MAX_LENGTH} characters')
    return text


def _parse(text: str) -> ast.Expression:
    """The syntax tree of ``text``, checked to have at most MAX_NODES nodes."""
    try:
        tree = ast.parse(text.strip(), mode='eval')
    except SyntaxError as err:
        raise ExpressionError(f'{text!r} is not a valid expression: {err.msg}') from err
    except (RecursionError, MemoryError, ValueError) as err:
        raise ExpressionError(f'{text[:40]!r}...: too deeply nested') from err
    size = sum(1 for _ in ast.walk(tree))
    if size > MAX_NODES:
        raise ExpressionError(f'{text[:40]!r}...: {size} syntax nodes, more than {MAX_NODES}')
    return tree


class _ClosureBuilder:
    """Turns the syntax tree of one expression into closures ``fn(k, sample) -> float``.

    Only whitelisted nodes are turned into closures; any other node is an
    :class:`ExpressionError` naming it and its column. While building, the signal samples met
    are recorded in ``max_lag``, ``min_lag`` and ``channels`` (see :class:`Expression`).
    """

    def __init__(self, text: str, allow_signals: bool):
        self.text = text
        self.allow_signals = allow_signals
        self.max_lag = {'y': -1, 'u': -1}
        self.min_lag = {'y': -1, 'u': -1}
        self.channels = {'y': -1, 'u': -1}

    def fail(self, node: ast.AST, why: str) -> ExpressionError:
        """The error for ``node``: the expression, why, and the node's column (1-based)."""
        return ExpressionError(
            f'{self.text!r}: {why} (column {getattr(node, "col_offset", 0) + 1})')

    def build(self, node: ast.AST) -> Callable[[int, Sample], float]:
        """The closure of ``node``, folded to its value when it has no k or signals."""
        return self.fold(node, self.build_node(node))

    def fold(self, node: ast.AST,
             fn: Callable[[int, Sample], float]) -> Callable[[int, Sample], float]:
        """``fn``, or its one value when ``node`` depends on neither k nor a signal."""
        # A part without k or signals has one value: compute it now, so that 1/0, log(-1) or
        # 10**10**10 is an error of the file when it is loaded, not a failure of the run.
        if _uses_signals_or_k(node):
            return fn
        try:
            value = float(fn(0, _no_sample))
        except (ArithmeticError, ValueError, TypeError) as err:
            raise self.fail(node, f'{ast.unparse(node)} cannot be computed: {err}') from err
        if not math.isfinite(value):
            raise self.fail(node, f'{ast.unparse(node)} is not finite ({value})')
        return lambda k, s: value

    def build_node(self, node: ast.AST) -> Callable[[int, Sample], float]:
        """The closure of ``node`` by its kind; an error for a kind not on the whitelist."""
        if isinstance(node, ast.Expression):
            return self.build_node(node.body)
        if isinstance(node, ast.Constant):
            return self.constant(node)
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            op, left = _BINARY[type(node.op)], self.build(node.left)
            right = self.build(node.right)
            if isinstance(node.op, ast.Pow):
                return lambda k, s: _safe_pow(left(k, s), right(k, s))
            return lambda k, s: op(left(k, s), right(k, s))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            op, operand = _UNARY[type(node.op)], self.build(node.operand)
            return lambda k, s: op(operand(k, s))
        if isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _COMPARE:
            op, left = _COMPARE[type(node.ops[0])], self.build(node.left)
            right = self.build(node.comparators[0])
            return lambda k, s: 1.0 if op(left(k, s), right(k, s)) else 0.0
        if isinstance(node, ast.IfExp):
            test, body = self.build(node.test), self.build(node.body)
            orelse = self.build(node.orelse)
            return lambda k, s: body(k, s) if test(k, s) else orelse(k, s)
        if isinstance(node, ast.Call):
            return self.call(node)
        raise self.fail(node, f'{type(node).__name__} is not allowed in an expression')

    def constant(self, node: ast.Constant) -> Callable[[int, Sample], float]:
        """A finite int or float literal."""
        if type(node.value) not in (int, float):
            raise self.fail(node, f'constant {node.value!r} is not a number')
        try:
            value = float(node.value)
        except OverflowError as err:
            raise self.fail(node, 'number too large') from err
        if not math.isfinite(value):
            raise self.fail(node, 'number too large')
        return lambda k, s: value

    def name(self, node: ast.Name) -> Callable[[int, Sample], float]:
        """The step index ``k`` or one of CONSTANTS."""
        if node.id == 'k':
            return lambda k, s: float(k)
        if node.id in CONSTANTS:
            value = CONSTANTS[node.id]
            return lambda k, s: value
        raise self.fail(node, f'unknown name {node.id!r}')

    def call(self, node: ast.Call) -> Callable[[int, Sample], float]:
        """A plain call by name: a signal sample ``y(k-i)``, or one of FUNCTIONS with as many
        arguments as ARITY allows."""
        if node.keywords or not isinstance(node.func, ast.Name):
            raise self.fail(node, 'only plain calls such as sin(x) or y(k-1) are allowed')
        name = node.func.id
        match = _SIGNAL.match(name)
        if match:
            return self.signal_sample(node, name, match)
        if name not in FUNCTIONS:
            allowed = ', '.join(sorted(FUNCTIONS))
            raise self.fail(node, f'unknown function {name!r}; allowed: {allowed}')
        fn = FUNCTIONS[name]
        args = [self.build(a) for a in node.args]
        least, most = ARITY[name]
        if not least <= len(args) <= most:
            count = least if least == most else f'{least} to {most}'
            raise self.fail(node, f'{name}() takes {count} argument(s), got {len(args)}')
        if len(args) == 1:
            arg = args[0]
            return lambda k, s: fn(arg(k, s))
        return lambda k, s: fn(*(a(k, s) for a in args))

    def signal_sample(self, node: ast.Call, name: str,
                      match: re.Match) -> Callable[[int, Sample], float]:
        """A sample ``y(k-i)``/``u2(k)`` ...; records its lag and channel."""
        if not self.allow_signals:
            raise self.fail(node, f'signal {name}(...) is not available here, only k')
        if len(node.args) != 1:
            raise self.fail(node, f'{name}(...) takes one argument, e.g. {name}(k-1)')
        kind = match.group(1)
        channel = int(match.group(2) or 1) - 1
        lag = self.lag_of(node.args[0])
        self.max_lag[kind] = max(self.max_lag[kind], lag)
        self.min_lag[kind] = lag if self.min_lag[kind] < 0 else min(self.min_lag[kind], lag)
        self.channels[kind] = max(self.channels[kind], channel)
        return lambda k, s: s(kind, channel, lag)

    def lag_of(self, node: ast.AST) -> int:
        """The lag (steps, 0 to MAX_LAG) of a signal sample's argument: k or k - <int>."""
        if isinstance(node, ast.Name) and node.id == 'k':
            return 0
        if (isinstance(node, ast.BinOp) and isinstance(node.op, ast.Sub)
                and isinstance(node.left, ast.Name) and node.left.id == 'k'
                and isinstance(node.right, ast.Constant) and type(node.right.value) is int):
            lag = node.right.value
            if not 0 <= lag <= MAX_LAG:
                raise self.fail(node, f'lag must be between 0 and {MAX_LAG}')
            return lag
        raise self.fail(node, 'a signal sample takes k or k-<integer>, e.g. y(k-1)')


def _uses_signals_or_k(node: ast.AST) -> bool:
    """Whether the value of ``node`` depends on the step index or on a signal sample."""
    for sub in ast.walk(node):
        if isinstance(sub, ast.Name) and (sub.id == 'k' or _SIGNAL.match(sub.id)):
            return True
    return False


def _no_sample(kind: str, channel: int, lag: int) -> float:
    raise ExpressionError('a constant part has no signals')


def _safe_pow(base: float, exponent: float) -> float:
    # Guard against 9**9**9-style expressions that would hang or exhaust memory.
    if abs(exponent) > 1000:
        raise OverflowError('exponent larger than 1000')
    result = base ** exponent
    if isinstance(result, complex):
        raise ValueError('negative base with a fractional exponent')
    return result


def evaluate_series(expression: Expression, ks: Sequence[int]) -> list[float]:
    """Evaluate an expression of ``k`` only (no signals) at each step of ``ks``."""
    def no_signals(kind: str, channel: int, lag: int) -> float:
        raise ExpressionError(f'{expression.source!r}: signals are not available here')
    return [expression(k, no_signals) for k in ks]
