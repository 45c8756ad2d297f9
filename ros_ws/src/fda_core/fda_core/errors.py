"""The project's errors: every error it raises on bad input derives from FdaError."""

import sys
from typing import Any, Callable


class FdaError(Exception):
    """Root of the project's errors."""


class ExpressionError(FdaError):
    """A math expression of a scenario is malformed or uses something not allowed."""


class ScenarioError(FdaError):
    """A scenario (or parameter) file is malformed; names the file and the field."""

    def __init__(self, message: str, *, path: str = '<scenario>', field: str = '') -> None:
        self.path = path
        self.field = field
        self.reason = message
        where = f'{path}: {field}: ' if field else f'{path}: '
        super().__init__(where + message)


class ParameterError(FdaError):
    """A ROS parameter of a node is missing, of the wrong type or out of range; names it."""

    def __init__(self, message: str, *, name: str) -> None:
        self.name = name
        super().__init__(f'parameter {name}: {message}')


def command_exit(execute: Callable[[Any], int], args: Any, *,
                 errors: tuple = (FdaError,)) -> int:
    """The exit code of a command-line tool's ``execute(args)``: a bad input (one of
    ``errors``) is one line ``error: ...`` on stderr and exit code 2, not a traceback."""
    try:
        return execute(args)
    except errors as err:
        print(f'error: {" ".join(str(err).split())}', file=sys.stderr)
        return 2
