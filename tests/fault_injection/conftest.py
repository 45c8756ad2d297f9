"""The fault-injection suite's ledger: every test records the faults it injected and what came
through, and the session ends with one table (faults injected, survived, messages lost before
the fault, NaN reaching the actuator, commands from foreign publishers accepted).

Run alone with `scripts/test.sh tests/fault_injection`.
"""
from __future__ import annotations

import dataclasses

import pytest


@dataclasses.dataclass
class FaultRecord:
    """One injected fault and what the graph let through."""

    fault: str                      # short name, e.g. 'relay drop 10 %'
    survived: bool                  # the graph kept its required behaviour
    lost_before_fault: int = 0      # recorded messages from before the fault that were lost
    nan_to_actuator: int = 0        # non-finite commands that reached the actuator
    foreign_accepted: int = 0       # commands from publishers other than the regulator accepted
    detail: str = ''                # one line: what was measured


@dataclasses.dataclass
class FaultLedger:
    records: list = dataclasses.field(default_factory=list)

    def record(self, fault: str, *, survived: bool, lost_before_fault: int = 0,
               nan_to_actuator: int = 0, foreign_accepted: int = 0, detail: str = '') -> None:
        self.records.append(FaultRecord(
            fault=fault, survived=bool(survived), lost_before_fault=int(lost_before_fault),
            nan_to_actuator=int(nan_to_actuator), foreign_accepted=int(foreign_accepted),
            detail=detail))


_LEDGER_KEY = pytest.StashKey[FaultLedger]()


def pytest_configure(config) -> None:
    config.stash[_LEDGER_KEY] = FaultLedger()


@pytest.fixture
def fault_ledger(request) -> FaultLedger:
    """Record each injected fault: ``fault_ledger.record('name', survived=..., ...)``. Record
    before asserting, so a failing test still shows in the table."""
    return request.config.stash[_LEDGER_KEY]


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    ledger = config.stash.get(_LEDGER_KEY, None)
    if ledger is None or not ledger.records:
        return
    rows = ledger.records
    write = terminalreporter.write_line
    terminalreporter.section('fault injection')
    width = max(len(r.fault) for r in rows)
    write(f'{"fault":<{width}}  survived  lost  nan->act  foreign  detail')
    for r in rows:
        write(f'{r.fault:<{width}}  {"yes" if r.survived else "NO":<8}  {r.lost_before_fault:>4}'
              f'  {r.nan_to_actuator:>8}  {r.foreign_accepted:>7}  {r.detail}')
    write(f'faults injected: {len(rows)}; survived: {sum(r.survived for r in rows)}; '
          f'messages lost before the fault: {sum(r.lost_before_fault for r in rows)}; '
          f'NaN reaching the actuator: {sum(r.nan_to_actuator for r in rows)}; '
          f'commands from foreign publishers accepted: {sum(r.foreign_accepted for r in rows)}')
