"""Source selection (Fig. 3.2; Fig. 6.1, 6.2): which law's u(k) drives the plant."""
import pytest
from fda_core.codes import (SOURCE_NOMINAL, SOURCE_POST_FAILURE, SOURCE_REGULATOR,
                            STATUS_ANTICIPATED, STATUS_FALSE_ALARM, STATUS_NOMINAL,
                            STATUS_UNANTICIPATED)
from fda_core.errors import ScenarioError
from fda_regulator.source_selection import Selection, SourceSelection


class Bank:
    """A post-failure bank whose action of model m returns the string m."""

    path = 'banks/test.yaml'

    def __init__(self, *names):
        self.actions = {name: (lambda k, yd_next, yd, name=name: name) for name in names}

    def action(self, name):
        return self.actions.get(name)


def selection(bank=('pf1', 'pf2')):
    return SourceSelection(Bank(*bank))


@pytest.mark.parametrize('alarm, running, source', [
    (False, False, SOURCE_NOMINAL),
    (True, False, SOURCE_NOMINAL),      # no estimator yet (or law 'nominal'): nominal
    (True, True, SOURCE_REGULATOR),
])
def test_without_the_diagnosis_the_alarm_decides(alarm, running, source):
    s = selection()
    chosen = s.select(alarm=alarm)
    assert chosen == Selection(unanticipated=alarm, keep_estimator=True)
    assert s.source(chosen, regulator_running=running) == source


def test_anticipated_with_a_bank_model_picks_its_post_failure_action():
    s = selection()
    chosen = s.select(alarm=True, status=STATUS_ANTICIPATED, matched='pf2')
    assert not chosen.unanticipated and not chosen.keep_estimator
    assert chosen.model == 'pf2' and chosen.law == 'post_failure:pf2'
    assert chosen.action(7, None, None) == 'pf2'
    # the post-failure action drives whatever the state of the estimator
    for running in (False, True):
        assert s.source(chosen, regulator_running=running) == SOURCE_POST_FAILURE
    assert s.recognized == 'pf2'


def test_anticipated_with_a_model_the_bank_lacks_is_an_error_of_the_bank_file():
    with pytest.raises(ScenarioError, match="'pf9'") as err:
        selection().select(alarm=True, status=STATUS_ANTICIPATED, matched='pf9')
    assert 'banks/test.yaml' in str(err.value)


def test_unanticipated_runs_the_on_line_regulator():
    s = selection()
    chosen = s.select(alarm=True, status=STATUS_UNANTICIPATED, matched='')
    assert chosen.unanticipated and chosen.keep_estimator and chosen.action is None
    assert s.source(chosen, regulator_running=True) == SOURCE_REGULATOR
    assert s.source(chosen, regulator_running=False) == SOURCE_NOMINAL   # diverged


@pytest.mark.parametrize('status', [STATUS_NOMINAL, STATUS_FALSE_ALARM])
def test_nominal_or_a_false_alarm_drops_the_estimator_and_the_recognized_model(status):
    s = selection()
    s.select(alarm=True, status=STATUS_ANTICIPATED, matched='pf1')
    chosen = s.select(alarm=True, status=status, matched='')
    assert not chosen.unanticipated and not chosen.keep_estimator
    assert s.source(chosen, regulator_running=False) == SOURCE_NOMINAL
    assert s.recognized == '' and s.while_warming_up() is None


def test_while_the_estimator_warms_up_the_model_recognized_last_drives():
    s = selection()
    assert s.while_warming_up() is None        # nothing recognized: the nominal controller
    s.select(alarm=True, status=STATUS_ANTICIPATED, matched='pf1')
    s.select(alarm=True, status=STATUS_UNANTICIPATED, matched='')   # recognized stays pf1
    warm = s.while_warming_up()
    assert warm.law == 'post_failure:pf1' and warm.action(3, None, None) == 'pf1'
