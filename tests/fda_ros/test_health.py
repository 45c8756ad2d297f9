"""fda_ros.health.first_rule: a node's health is the first (worst) condition that holds."""
import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from fda_ros.health import first_rule

RULES = ((False, DiagnosticStatus.ERROR, 'lost'),
         (True, DiagnosticStatus.STALE, 'late'),
         (True, DiagnosticStatus.WARN, 'rejected'))


@pytest.mark.parametrize('rules, expected', [
    (RULES, (DiagnosticStatus.STALE, 'late')),             # the first that holds, not the last
    (RULES[:1], (DiagnosticStatus.OK, 'fine')),            # none holds: otherwise
    ((), (DiagnosticStatus.OK, 'fine')),
    (((3, DiagnosticStatus.WARN, 'restarted 3 times'),),   # a count holds when nonzero
     (DiagnosticStatus.WARN, 'restarted 3 times')),
    ((('', DiagnosticStatus.ERROR, 'emergency'),), (DiagnosticStatus.OK, 'fine')),
])
def test_first_rule(rules, expected):
    assert first_rule(rules, (DiagnosticStatus.OK, 'fine')) == expected
