"""The scenario blocks the diagnosis package consumes: ``detector`` (the detection (3.57),
(6.1)) and ``diagnosis`` (the multiple-model FDA of chapter VI against the post-failure bank),
each a typed spec with its defaults stated once; and :class:`DetectionSetup`, what the detector
and the diagnosis nodes run on."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from fda_core.bank import BANK_DEFAULTS, BankSpec
from fda_core.config import MAX_STEPS, Fields
from fda_core.delegate import delegate
from fda_core.nominal import NominalSpec
from fda_plant.spec import ScenarioBase, ScenarioSetup

# the text's windowed detectors (3.57), (6.1) and chapter V's absolute-value kinds; Page's
# two-sided CUSUM of the same signals, the classical baseline
WINDOWED_DETECTORS = ('tracking_mse', 'residual_mse', 'tracking_abs', 'residual_abs')
CUSUM_DETECTORS = ('tracking_cusum', 'residual_cusum')
DETECTORS = WINDOWED_DETECTORS + CUSUM_DETECTORS
# the detectors the diagnosis of chapter VI runs on: those of the residual y - ny
DIAGNOSIS_DETECTORS = ('residual_mse', 'residual_cusum')
DETECTOR_DEFAULTS: dict[str, Any] = {'type': 'tracking_mse', 'window': 5, 'threshold': 1e-5,
                                     'evaluate_every': 1, 'forced_alarm_step': None,
                                     'start_step': 0, 'drift': 0.0}
DIAGNOSIS_DEFAULTS: dict[str, Any] = {**BANK_DEFAULTS, 'window': 10, 'confirm_windows': 2}


@dataclass(frozen=True)
class DetectorSpec:
    """The fault detector: a statistic of y against y_d (tracking) or against the nominal
    model's ny (residual), compared with a threshold: windowed (the text's), or Page's CUSUM."""

    type: str             # one of DETECTORS
    window: int           # omega_f: samples of the statistic (CUSUM: of the first decision)
    threshold: float      # lambda (plant units^2 for the mse detectors, plant units for abs),
    #                       or the CUSUM's h (plant units)
    every: int            # evaluate every this many steps
    forced_alarm_step: int  # injected false alarm (section 4.1.4); -1: none
    start_step: int       # the first step evaluated (start-up left out)
    drift: float = 0.0    # the CUSUM's nu (plant units); unused by the windowed detectors

    @property
    def residual(self) -> bool:
        """(6.1): compares y(k) with the nominal model's ny(k) instead of y_d(k)."""
        return self.type.startswith('residual')

    @property
    def cusum(self) -> bool:
        """Page's two-sided CUSUM instead of a windowed statistic."""
        return self.type in CUSUM_DETECTORS

    @classmethod
    def from_mapping(cls, raw: dict, f: Fields, *, n_outputs: int) -> 'DetectorSpec':
        """From the scenario mapping ``raw``; its resolved ``detector`` block goes back in."""
        det = raw['detector'] = f.mapping(raw.get('detector'), 'detector', DETECTOR_DEFAULTS)
        detector_type = f.choice(det['type'], 'detector.type', DETECTORS)
        spec = cls(
            type=detector_type,
            window=f.integer(det['window'], 'detector.window', low=1, high=100_000),
            threshold=f.number(det['threshold'], 'detector.threshold', positive=True),
            every=f.integer(det['evaluate_every'], 'detector.evaluate_every', low=1,
                            high=100_000),
            forced_alarm_step=-1 if det['forced_alarm_step'] is None else f.integer(
                det['forced_alarm_step'], 'detector.forced_alarm_step', low=0),
            start_step=f.integer(det['start_step'], 'detector.start_step', low=0,
                                 high=MAX_STEPS),
            drift=f.number(det['drift'], 'detector.drift', nonnegative=True))
        if detector_type.endswith('_abs') and n_outputs != 1:
            raise f.error('detector.type', 'the absolute-value detectors (chapter V) are SISO')
        return spec


@dataclass(frozen=True)
class DiagnosisSpec:
    """The multiple-model FDA of chapter VI: diagnosis against the post-failure bank."""

    window: int           # omega_fdiag of (6.2) (samples)
    confirm_windows: int  # quiet detector evaluations that revoke an alarm
    bank: BankSpec        # whether the run diagnoses, and against which bank

    enabled = delegate('bank.enabled', 'Whether the run diagnoses at all.')
    use_bank = delegate('bank.use_bank', 'Whether the diagnosis matches against the bank.')
    threshold = delegate('bank.threshold', 'The threshold of (6.2) of bank entries without '
                         'their own (plant units^2).')

    @classmethod
    def from_mapping(cls, raw: dict, f: Fields, *, detector: DetectorSpec, n_outputs: int,
                     n_inputs: int) -> 'DiagnosisSpec':
        """From the scenario mapping ``raw``; its resolved ``diagnosis`` block goes back in."""
        diag = raw['diagnosis'] = f.mapping(raw.get('diagnosis'), 'diagnosis',
                                            DIAGNOSIS_DEFAULTS)
        window = f.integer(diag['window'], 'diagnosis.window', low=1, high=100_000)
        confirm = f.integer(diag['confirm_windows'], 'diagnosis.confirm_windows', low=1,
                            high=1000)
        bank = BankSpec.from_mapping(diag, f, n_outputs=n_outputs, n_inputs=n_inputs)
        if bank.enabled and detector.type not in DIAGNOSIS_DETECTORS:
            raise f.error('detector.type', "the diagnosis compares y - ny: it needs a "
                          "detector of the residual (6.1), 'residual_mse' or 'residual_cusum'")
        return cls(window=window, confirm_windows=confirm, bank=bank)


@dataclass(frozen=True, kw_only=True)
class DetectionSetup(ScenarioSetup):
    """What the detector and the diagnosis run on: besides the run, the plant and its
    reference (y_d(k) of the tracking detectors), the nominal model N^y (ny(k) of (6.1)), the
    detector and the diagnosis."""

    nominal: NominalSpec
    detector: DetectorSpec
    diagnosis: DiagnosisSpec

    @classmethod
    def from_base(cls, base: ScenarioBase) -> 'DetectionSetup':
        """The detection's blocks on top of ``base``."""
        raw, f, model = base.raw, base.f, base.model
        nominal = NominalSpec.from_mapping(raw.get('regulator'), f, plant_model=base.plant.model)
        detector = DetectorSpec.from_mapping(raw, f, n_outputs=model.n_outputs)
        diagnosis = DiagnosisSpec.from_mapping(raw, f, detector=detector,
                                               n_outputs=model.n_outputs,
                                               n_inputs=model.n_inputs)
        return cls(**cls.shared(base), nominal=nominal, detector=detector, diagnosis=diagnosis)
