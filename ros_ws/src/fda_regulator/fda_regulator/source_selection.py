"""Which law's u(k) drives the plant, step by step: the source of Fig. 3.2, and with the
multiple-model FDA of chapter VI the one source the diagnosis picks (Fig. 6.1, 6.2).

The sources are the SOURCE_* codes of :mod:`fda_core.codes`:

- SOURCE_NOMINAL: the nominal controller ((4.3), (4.9) or an off-line NN controller), on a
  healthy plant, while no estimator runs or after it diverged;
- SOURCE_POST_FAILURE: the post-failure action of the bank model the diagnosis recognized
  (ANTICIPATED, section 6.1), and while the estimator of a later unanticipated failure warms
  up, of the model recognized last;
- SOURCE_REGULATOR: the on-line regulator (estimator NF and control law), from the first
  alarm on (Fig. 3.2) or while the diagnosis says UNANTICIPATED (Fig. 6.2).

Nothing here computes a u(k): :class:`SourceSelection` says which law the regulator asks.
"""
from __future__ import annotations

from dataclasses import dataclass

from fda_core.codes import (SOURCE_NOMINAL, SOURCE_POST_FAILURE, SOURCE_REGULATOR,
                            STATUS_ANTICIPATED, STATUS_UNANTICIPATED)
from fda_core.errors import ScenarioError

from .post_failure import Action, PostFailureBank


@dataclass(frozen=True)
class Selection:
    """What the health of step k asks of the regulator.

    Attributes
    ----------
    unanticipated : bool
        The on-line regulator's case: the alarm is on (Fig. 3.2), or the diagnosis says
        UNANTICIPATED (Fig. 6.2). An estimator starts if none runs.
    keep_estimator : bool
        False when the diagnosis says anything but UNANTICIPATED: the running estimator is
        dropped, and a fresh one starts on the next unanticipated step.
    model : str
        The bank model whose post-failure action drives ('' for none).
    action : Action or None
        That model's post-failure action.
    """

    unanticipated: bool
    keep_estimator: bool = True
    model: str = ''
    action: Action | None = None

    @property
    def law(self) -> str:
        """The name of the post-failure law, as :class:`~fda_regulator.regulator.Decision`
        reports it."""
        return f'post_failure:{self.model}'


class SourceSelection:
    """Picks the source of each step from its health and the state of the estimator.

    Parameters
    ----------
    post_failure_bank : PostFailureBank
        The actions of the bank models (empty without the diagnosis of chapter VI).

    Attributes
    ----------
    recognized : str
        The bank model of the last ANTICIPATED status; '' after a NOMINAL or FALSE_ALARM
        status (chapter VI).
    last_source : int
        The SOURCE_* code of the last decided step: a held step (sensor fault) reports it.
    """

    def __init__(self, post_failure_bank: PostFailureBank) -> None:
        self.post_failure_bank = post_failure_bank
        self.recognized = ''
        self.last_source = SOURCE_NOMINAL

    def select(self, *, alarm: bool, status: int | None = None, matched: str = '') -> Selection:
        """The health of step k: the ``alarm`` (Fig. 3.2), or with the diagnosis of chapter
        VI its ``status`` (a STATUS_* code) and ``matched`` bank model (Fig. 6.1), which
        decide alone. Raises ScenarioError when the diagnosis names a model the bank lacks."""
        if status is None:   # Fig. 3.2: the regulator runs from the first alarm on
            return Selection(unanticipated=alarm)
        unanticipated = status == STATUS_UNANTICIPATED
        if status == STATUS_ANTICIPATED:
            action = self.post_failure_bank.action(matched)
            self.recognized = matched
            if action is None:
                raise ScenarioError(f'the diagnosis names bank model {matched!r}, which the '
                                    'regulator does not know', path=self.post_failure_bank.path)
            return Selection(unanticipated=False, keep_estimator=False, model=matched,
                             action=action)
        if not unanticipated:
            self.recognized = ''   # nominal again, or a false alarm
        return Selection(unanticipated=unanticipated, keep_estimator=unanticipated)

    @staticmethod
    def source(selection: Selection, *, regulator_running: bool) -> int:
        """The source of the step: the post-failure action if the selection has one, the
        on-line regulator if its estimator runs and has not diverged (it may still hand
        the step to :meth:`while_warming_up` or to the nominal controller), else nominal."""
        if selection.action is not None:
            return SOURCE_POST_FAILURE
        return SOURCE_REGULATOR if regulator_running else SOURCE_NOMINAL

    def while_warming_up(self) -> Selection | None:
        """What drives the plant while the estimator collects its first samples: after an
        anticipated failure (chapter VI) the post-failure action of the model recognized
        last, which held the plant until now and is still the best known model of it; None
        for the nominal controller."""
        action = self.post_failure_bank.action(self.recognized)
        if action is None:
            return None
        return Selection(unanticipated=True, model=self.recognized, action=action)
