"""The post-failure control actions of the bank (section 6.1): for every bank model, the u(k)
that drives the plant once the diagnosis recognizes that model (ANTICIPATED, Fig. 6.1).

A model's action is 'compensate', the nominal controller aimed at its own target minus the
model's signature pf(k+1) (for (4.3) exactly the post-failure actions (6.4)), or an off-line
NN post-failure controller (section 6.2.2).
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from fda_core.errors import FdaError, ScenarioError
from fda_core.history import SignalHistory
from fda_core.nominal import NnNominalController

from .spec import RegulatorSetup

# action(k, y_desired(k+1), y_desired(k)) -> u(k), shape (n_u,); y_desired of shape (n_y,)
Action = Callable[[int, np.ndarray, np.ndarray], np.ndarray]


class PostFailureBank:
    """The pre-stored control action of every bank model, by name.

    Parameters
    ----------
    setup : RegulatorSetup
        Its diagnosis bank (empty when the diagnosis is off), y(0), a and dt.
    n_outputs, n_inputs : int
        n_y and n_u of the plant.
    nominal : NominalController or NnNominalController
        The regulator's nominal controller: 'compensate' aims it at another target.
    history : SignalHistory
        The regulator's history, y(k) its newest output row when an action is called: the
        signatures pf(k+1) read it.
    free_gain : callable
        () -> the nominal model's (F, G) at step k, or None: what the nominal controller
        solves with.

    Attributes
    ----------
    actions : dict
        Bank model name -> :data:`Action`.
    controllers : list
        The NN post-failure controllers; they see every y(k) (:meth:`observe`), driving or
        not.
    path : str
        The bank file (for errors).
    """

    def __init__(self, setup: RegulatorSetup, *, n_outputs: int, n_inputs: int, nominal,
                 history: SignalHistory, free_gain: Callable) -> None:
        self.nominal = nominal
        self.history = history
        self.free_gain = free_gain
        self.actions: dict[str, Action] = {}
        self.controllers: list = []
        bank = setup.bank
        self.path = bank.path
        if not bank.enabled:
            return
        for entry in bank.entries:
            if entry.action == 'compensate':
                self.actions[entry.name] = self._compensating_action(entry.signature)
                continue
            try:
                controller = NnNominalController.load(
                    entry.action_controller, n_outputs=n_outputs, n_inputs=n_inputs,
                    y_initial=setup.plant.y_initial, a=setup.regulator.nominal.a,
                    dt=setup.plant.dt,
                    kind='post_failure_controller')
            except (OSError, ValueError, FdaError) as err:
                index = bank.entries.index(entry)
                raise ScenarioError(str(err), path=bank.path,
                                    field=f'bank[{index}].action_controller') from err
            self.controllers.append(controller)
            self.actions[entry.name] = self._controller_action(controller)

    def action(self, name: str) -> Action | None:
        """The action of bank model ``name``; None if the bank has no such model."""
        return self.actions.get(name)

    def observe(self, y: np.ndarray) -> None:
        """Take y(k), shape (n_y,), into every NN post-failure controller's history."""
        for controller in self.controllers:
            controller.observe(y)

    def _compensating_action(self, signature) -> Action:
        """The nominal controller aimed at its own target minus pf(k+1), the signature over
        the history (y(k) its newest row): for (4.3) exactly the post-failure control
        actions (6.4)."""
        history, nominal, free_gain = self.history, self.nominal, self.free_gain

        def act(k, yd_next, yd):
            sample = history.sampler(0)
            pf = signature(k, lambda kind, ch, lag: sample(kind, ch, lag, None))
            targets = nominal.targets(yd_next, yd) - pf
            return nominal.command_for(targets, free_gain=free_gain())
        return act

    @staticmethod
    def _controller_action(controller) -> Action:
        """An off-line NN post-failure controller (section 6.2.2); it sees every output."""
        def act(k, yd_next, yd):
            return controller.command(yd_next, yd)
        return act
