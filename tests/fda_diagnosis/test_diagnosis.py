"""Diagnosis against the post-failure bank (6.2) and the status logic of Fig. 6.2."""
import pathlib

import numpy as np
import pytest
from fda_bringup.scenario import parse_scenario
from fda_core.bank import BANK_DEFAULTS, load_bank
from fda_core.codes import (STATUS_ANTICIPATED, STATUS_FALSE_ALARM, STATUS_NOMINAL,
                            STATUS_UNANTICIPATED)
from fda_core.errors import ScenarioError
from fda_diagnosis.diagnosis import Diagnoser, Signatures, evaluation_due

ROOT = pathlib.Path(__file__).resolve().parents[2]
# the text's banks are SISO; entries without a threshold take the diagnosis default
SISO = {'n_outputs': 1, 'n_inputs': 1, 'default_threshold': BANK_DEFAULTS['threshold']}


def feed(diagnoser, residuals, signatures, alarms, every=5):
    out = []
    for k, (r, a) in enumerate(zip(residuals, alarms)):
        out.append(diagnoser.update(k, residual=r, signatures=signatures(k),
                                    evaluate=evaluation_due(k, window=5, every=every), alarm=a))
    return out


def test_evaluation_schedule_of_6_1():
    assert [k for k in range(20) if evaluation_due(k, window=5, every=5)] == [4, 9, 14, 19]
    assert [k for k in range(7) if evaluation_due(k, window=5, every=1)] == [4, 5, 6]


def test_alarm_is_unanticipated_until_the_signature_matches_then_anticipated():
    d = Diagnoser(names=['pf1', 'pf2'], thresholds=[1e-4, 1e-4], window=10)
    # failure pf2 = 0.3 from step 20; alarm from the evaluation at 24
    residual = [0.0] * 20 + [0.3] * 40
    out = feed(d, residual, lambda k: [0.1, 0.3], [k >= 24 for k in range(60)])
    status = [o.status for o in out]
    assert status[:24] == [STATUS_NOMINAL] * 24
    assert status[24] == STATUS_UNANTICIPATED          # window still holds pre-failure samples
    first = next(k for k, o in enumerate(out) if o.status == STATUS_ANTICIPATED)
    assert first == 29 and out[first].matched == 'pf2'   # the first full window of pf2
    np.testing.assert_allclose(out[40].scores, [10 * 0.2 ** 2, 0.0], atol=1e-12)


def test_best_match_under_its_own_threshold_wins():
    d = Diagnoser(names=['a', 'b'], thresholds=[1.0, 1e-12], window=5)
    out = feed(d, [0.3] * 10, lambda k: [0.31, 0.3001], [True] * 10)
    # b fits better but is over its (tight) threshold; a is under its own
    assert out[-1].status == STATUS_ANTICIPATED and out[-1].matched == 'a'


def test_quiet_windows_revoke_the_alarm_false_alarm_then_nominal():
    d = Diagnoser(names=['pf1'], thresholds=[1e-6], window=5, confirm_windows=2)
    alarms = [4 <= k < 10 for k in range(40)]   # a burst
    out = feed(d, [0.0] * 40, lambda k: [0.5], alarms)
    status = [o.status for o in out]
    assert status[4] == STATUS_UNANTICIPATED
    assert status[14] == STATUS_UNANTICIPATED    # first quiet evaluation: not yet
    assert status[19] == STATUS_FALSE_ALARM      # second: the double check
    assert status[24] == STATUS_NOMINAL


def test_a_quiet_residual_the_matched_model_explains_keeps_it():
    d = Diagnoser(names=['pf1'], thresholds=[1e-4], window=5, confirm_windows=2)
    out = feed(d, [0.01] * 60, lambda k: [0.01], [k < 20 for k in range(60)])
    assert {o.status for o in out[10:]} == {STATUS_ANTICIPATED}


def test_without_the_bank_every_alarm_is_unanticipated():
    d = Diagnoser(names=['pf1'], thresholds=[1.0], window=5, use_bank=False)
    out = feed(d, [0.3] * 20, lambda k: [0.3], [True] * 20)
    assert {o.status for o in out[4:]} == {STATUS_UNANTICIPATED}


def test_expression_signature_is_evaluated_one_step_back():
    bank = load_bank(ROOT / 'scenarios' / 'banks' / 'case1_6_3.yaml', **SISO)
    sig = Signatures(bank, 1)
    y = {0: 0.5, 1: 0.4, 2: 0.2}   # lag -> y(k - lag) as seen at k

    def sampler(kind, channel, lag):   # already shifted: lag 0 is y(k-1)
        return y[lag + 1]
    values = sig.evaluate(sampler)
    np.testing.assert_allclose(values, [1 - np.exp(-0.7 * abs(0.4 - 0.2)), 0.46 * 0.4 * 0.2,
                                        0.5 * np.sin(0.08), 0.6 * np.cos(0.08)], rtol=1e-12)


BAD_BANKS = [
    ('', 'empty file'),
    ('bank: []\n', 'non-empty list'),
    ('bank: [{name: a}]\n', 'either signature'),
    ('bank: [{signature: "y(k)", signature_model: m}]\n', 'either signature'),
    ('bank: [{signature: "open(y(k))"}]\n', 'unknown function'),
    ('bank: [{signature: "y(k)", threshold: 0}]\n', 'must be > 0'),
    ('bank: [{signature: "y(k)", action: pray}]\n', 'expected one of'),
    ('bank: [{signature: "y(k)", action: controller}]\n', 'needs an NN'),
    ('bank: [{signature: "u(k)"}]\n', 'free of u'),
    ('bank: [{signature: "y(k)"}, {signature: "y(k)", name: post_failure_1}]\n', 'duplicate'),
    ('bank: [{signature: "y2(k)"}]\n', 'uses y2'),
    ('bank: [{signature: "y(k)", colour: red}]\n', 'unknown key'),
    ('bank: {a: 1}\n', 'non-empty list'),
    ('bank: [{signature: "y(k)"}]\nbank: []\n', 'duplicate key'),
]


@pytest.mark.parametrize('text, message', BAD_BANKS)
def test_bad_bank_files_name_the_file_and_field(tmp_path, text, message):
    path = tmp_path / 'bank.yaml'
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message) as info:
        load_bank(path, **SISO)
    assert str(path) in str(info.value)


def test_scenario_diagnosis_fields(tmp_path):
    (tmp_path / 'bank.yaml').write_text('bank: [{name: pf, signature: "0.1*y(k)"}]\n')
    text = ('detector: {type: residual_mse}\n'
            'diagnosis: {enabled: true, bank: bank.yaml}\n'
            'failures: [{T: 5, expression: "0.1*y(k)", bank_model: pf}]\n')
    (tmp_path / 's.yaml').write_text(text)
    from fda_bringup.scenario import load_scenario
    s = load_scenario(tmp_path / 's.yaml')
    assert s.diagnosis.enabled and s.diagnosis.bank.entries[0].name == 'pf'
    assert s.raw['diagnosis']['bank'] == str(tmp_path / 'bank.yaml')  # found from anywhere
    with pytest.raises(ScenarioError, match='residual_mse'):
        parse_scenario(text.replace('residual_mse', 'tracking_mse'), path=str(tmp_path / 'x'))
    with pytest.raises(ScenarioError, match='not in the bank'):
        parse_scenario(text.replace('bank_model: pf', 'bank_model: other'),
                       path=str(tmp_path / 'x'))
    with pytest.raises(ScenarioError, match='needs a bank'):
        parse_scenario('detector: {type: residual_mse}\ndiagnosis: {enabled: true}\n')


def test_signatures_see_the_step_index_of_the_sample_they_predict(tmp_path):
    bank = tmp_path / 'bank.yaml'
    bank.write_text('bank: [{name: late, signature: "y(k)*(k > 100)"}]\n')
    sig = Signatures(load_bank(bank, **SISO), 1)

    def sampler(kind, channel, lag):
        return 2.0
    # pf(k) predicts y(k) from step k-1: at k = 101 the expression sees k - 1 = 100
    assert sig.evaluate(sampler, k=100)[0] == 0.0
    assert sig.evaluate(sampler, k=101)[0] == 2.0


def test_a_multi_output_plant_is_refused_by_the_diagnosis(tmp_path):
    from fda_diagnosis.diagnosis import DiagnosisCore
    (tmp_path / 'bank.yaml').write_text('bank: [{signature: "0.1*y2(k)"}]\n')
    (tmp_path / 's.yaml').write_text(
        'plant: {model: three_tank}\ndetector: {type: residual_mse}\n'
        'diagnosis: {enabled: true, bank: bank.yaml}\n')
    from fda_bringup.scenario import load_scenario
    s = load_scenario(tmp_path / 's.yaml')   # y2 of a 3-output plant is fine in the bank
    with pytest.raises(ScenarioError, match='single-output') as info:
        DiagnosisCore(s.detection_setup)
    assert info.value.field == 'diagnosis.enabled'
