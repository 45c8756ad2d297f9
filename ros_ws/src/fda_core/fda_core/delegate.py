"""Read-only attributes that read a part's attribute: ``enabled = delegate('bank.enabled')``
on a class reads ``self.bank.enabled``. For the one-line properties a composed object offers
of its parts, so that each is declared once, with its meaning, on one line."""
from __future__ import annotations

from typing import Any


class delegate:   # noqa: N801 - used like property
    """A read-only attribute of the instance's dotted ``path`` (e.g. ``'supervision.step'``).

    Parameters
    ----------
    path : str
        Attribute names from the instance, joined by dots.
    doc : str
        What the attribute is (its docstring).
    """

    def __init__(self, path: str, doc: str = '') -> None:
        self.path = tuple(path.split('.'))
        self.__doc__ = doc or f'``{path}``'

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, instance: Any, owner: type | None = None) -> Any:
        if instance is None:
            return self
        value = instance
        for part in self.path:
            value = getattr(value, part)
        return value

    def __set__(self, instance: Any, value: Any) -> None:
        raise AttributeError(f'{self.name} is read-only (it reads {".".join(self.path)})')
