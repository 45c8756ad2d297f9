"""The post-failure bank of chapter VI: its file, and the part of a scenario's ``diagnosis``
block that says whether a run diagnoses against it. The diagnosis reads the signatures and
thresholds, the regulator the pre-stored control actions: both take it from here."""
from __future__ import annotations

import pathlib
from dataclasses import dataclass
from typing import Any

from .config import Fields, load_yaml
from .expr import Expression

ACTIONS = ('compensate', 'controller')
# the diagnosis block's keys read here (the diagnosis package adds its own)
BANK_DEFAULTS: dict[str, Any] = {'enabled': False, 'bank': None, 'use_bank': True,
                                 'threshold': 5e-6}
ENTRY_DEFAULTS: dict[str, Any] = {'name': None, 'signature': None, 'signature_model': None,
                                  'threshold': None, 'action': 'compensate',
                                  'action_controller': None}


@dataclass(frozen=True)
class BankEntry:
    """One post-failure model of the bank (section 6.1): its signature pf(k+1), the diagnostic
    threshold of (6.2) and the post-failure control action."""

    name: str
    signature: Expression | None  # pf(k+1) over y(k), y(k-1), u(k) ...; None: an NN model
    signature_model: str    # NN post-failure model (name or path); '' with an expression
    threshold: float        # of Psi_fdiag (6.2) (plant units^2)
    action: str             # 'compensate': the nominal controller aimed at its target - pf(k+1)
    action_controller: str  # NN post-failure controller (name or path) of action 'controller'


@dataclass(frozen=True)
class BankSpec:
    """Whether the run diagnoses (chapter VI), against which bank, and with which fallback
    threshold: the keys ``enabled``, ``bank``, ``use_bank`` and ``threshold`` of the scenario's
    ``diagnosis`` block."""

    enabled: bool
    use_bank: bool      # False: every alarm is unanticipated (the cost baseline)
    threshold: float    # the fallback of entries without their own (plant units^2)
    path: str           # the bank file ('' without one)
    entries: tuple      # BankEntry, in bank order

    @classmethod
    def from_mapping(cls, block: dict | None, f: Fields, *, n_outputs: int,
                     n_inputs: int) -> 'BankSpec':
        """From the scenario's ``diagnosis`` block (its other keys are the diagnosis
        package's); a relative bank path is resolved against the scenario file, and written
        back into ``block`` so that the dumped scenario finds it from the run folder too."""
        block = f.part(block, 'diagnosis')
        for key, default in BANK_DEFAULTS.items():
            block.setdefault(key, default)
        enabled = f.boolean(block['enabled'], 'diagnosis.enabled')
        use_bank = f.boolean(block['use_bank'], 'diagnosis.use_bank')
        threshold = f.number(block['threshold'], 'diagnosis.threshold', positive=True)
        entries, path = (), ''
        if block['bank'] is not None:
            bank_file = pathlib.Path(f.string(block['bank'], 'diagnosis.bank'))
            if not bank_file.is_absolute():  # relative to the scenario file
                bank_file = pathlib.Path(f.path).resolve().parent / bank_file
            path = block['bank'] = str(bank_file)
            if not bank_file.is_file():
                raise f.error('diagnosis.bank', f'no bank file {path}')
            entries = load_bank(bank_file, n_outputs=n_outputs, n_inputs=n_inputs,
                                default_threshold=threshold)
        if enabled and block['bank'] is None and use_bank:
            raise f.error('diagnosis.bank', 'the diagnosis needs a bank file (or use_bank: '
                          'false for the all-unanticipated baseline)')
        return cls(enabled=enabled, use_bank=use_bank, threshold=threshold, path=path,
                   entries=entries)


def load_bank(path: str | pathlib.Path, *, n_outputs: int, n_inputs: int,
              default_threshold: float) -> tuple:
    """Read and validate the post-failure bank file ``path`` (YAML: ``bank: [entries]``);
    errors name the bank file and the field. Returns the BankEntry tuple, in file order."""
    path = pathlib.Path(path)
    raw = load_yaml(path, what=' the bank file')
    f = Fields(str(path))
    raw = f.mapping(raw, '', {'bank': None, 'description': ''})
    items = raw['bank']
    if not isinstance(items, list) or not items:
        raise f.error('bank', 'expected a non-empty list of post-failure models')
    entries, names = [], set()
    for i, item in enumerate(items):
        entry = _entry(f.mapping(item, f'bank[{i}]', ENTRY_DEFAULTS), f, f'bank[{i}]', i,
                       n_outputs=n_outputs, n_inputs=n_inputs,
                       default_threshold=default_threshold)
        if entry.name in names:
            raise f.error(f'bank[{i}].name', f'duplicate name {entry.name!r}')
        names.add(entry.name)
        entries.append(entry)
    return tuple(entries)


def _entry(item: dict, f: Fields, where: str, i: int, *, n_outputs: int, n_inputs: int,
           default_threshold: float) -> BankEntry:
    name = f.string(item['name'] if item['name'] is not None else f'post_failure_{i + 1}',
                    f'{where}.name')
    has_expr, has_model = item['signature'] is not None, item['signature_model'] is not None
    if has_expr == has_model:
        raise f.error(f'{where}.signature', 'give either signature (an expression) or '
                      'signature_model (an NN post-failure model), not both')
    signature = None
    if has_expr:
        signature = f.expression(item['signature'], f'{where}.signature')
        f.channels(signature, f'{where}.signature', n_outputs=n_outputs, n_inputs=n_inputs)
    model = f.string(item['signature_model'], f'{where}.signature_model') if has_model else ''
    threshold = default_threshold if item['threshold'] is None else f.number(
        item['threshold'], f'{where}.threshold', positive=True)
    action = f.choice(item['action'], f'{where}.action', ACTIONS)
    controller = ''
    if action == 'controller':
        if item['action_controller'] is None:
            raise f.error(f'{where}.action_controller', "action 'controller' needs an NN "
                          'post-failure controller')
        controller = f.string(item['action_controller'], f'{where}.action_controller')
    elif item['action_controller'] is not None:
        raise f.error(f'{where}.action_controller', "only with action: controller")
    if action == 'compensate' and signature is not None and signature.min_lag['u'] == 0:
        raise f.error(f'{where}.action', 'compensate needs a signature free of u(k); give '
                      'an NN controller (action: controller)')
    if action == 'compensate' and signature is None:
        raise f.error(f'{where}.action', 'compensate needs an expression signature; give an '
                      'NN controller (action: controller) with an NN signature')
    return BankEntry(name=name, signature=signature, signature_model=model,
                     threshold=threshold, action=action, action_controller=controller)
