"""Scenario files: one YAML file describes a run. A scenario is the composition of the specs
each package owns (run fields: fda_core.config; plant, failures, sensor faults, noise,
reference, hardware: fda_plant.spec; detector, diagnosis: fda_diagnosis.spec; regulator:
fda_regulator.spec; message loss and delay: fda_bringup.inject); loading validates every
field and names the file and the field on error.

The schema is documented field by field in docs/scenarios.md. A scenario never executes code.
Each node reads only the blocks it consumes (its package's setup); the run composes them all,
and hands each core its own setup (:attr:`Scenario.plant_setup`, ...).
"""
from __future__ import annotations

import pathlib
from dataclasses import dataclass, field
from typing import Any, Mapping

import yaml
from fda_core.config import (RUN_DEFAULTS, Fields, RunSpec, load_params_yaml, parse_yaml,
                             read_text)
from fda_core.errors import FdaError, ScenarioError
from fda_diagnosis.spec import (DETECTOR_DEFAULTS, DIAGNOSIS_DEFAULTS, DetectionSetup,
                                DetectorSpec, DiagnosisSpec)
from fda_plant.spec import (HARDWARE_DEFAULTS, NOISE_DEFAULTS, PLANT_DEFAULTS,
                            REFERENCE_DEFAULTS, HardwareSpec, NoiseSpec, PlantSetup, PlantSpec,
                            ReferenceSpec, ScenarioBase)
from fda_regulator.spec import REGULATOR_DEFAULTS, RegulatorSetup, RegulatorSpec

from .inject import inject_specs

DEFAULTS: dict[str, Any] = {
    **RUN_DEFAULTS, 'plant': PLANT_DEFAULTS, 'failures': [], 'sensor_faults': [],
    'noise': NOISE_DEFAULTS, 'reference': REFERENCE_DEFAULTS, 'regulator': REGULATOR_DEFAULTS,
    'detector': DETECTOR_DEFAULTS, 'diagnosis': DIAGNOSIS_DEFAULTS, 'inject': [],
    'hardware': HARDWARE_DEFAULTS}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; ``raw`` keeps the (defaults-filled) mapping it came from."""

    run: RunSpec
    plant: PlantSpec
    failures: tuple         # fda_plant.spec.FailureSpec
    sensor_faults: tuple    # fda_plant.sensors.SensorFault
    noise: NoiseSpec
    reference: ReferenceSpec
    regulator: RegulatorSpec
    detector: DetectorSpec
    diagnosis: DiagnosisSpec
    inject: tuple = ()      # fda_bringup.inject.InjectSpec: relays of the run graph
    hardware: HardwareSpec = HardwareSpec()   # what --hardware runs against
    raw: dict = field(repr=False, default_factory=dict)

    name = property(lambda self: self.run.name)
    path = property(lambda self: self.run.path)
    steps = property(lambda self: self.run.steps)
    seed = property(lambda self: self.run.seed)
    mode = property(lambda self: self.run.mode)
    period = property(lambda self: self.run.period, doc='real-time sampling period (s)')
    dt = property(lambda self: self.plant.dt, doc='the plant\'s sampling period (s)')

    @property
    def plant_setup(self) -> PlantSetup:
        """What the plant runs on."""
        return PlantSetup(run=self.run, plant=self.plant, failures=self.failures,
                          sensor_faults=self.sensor_faults, noise=self.noise,
                          reference=self.reference, raw=self.raw)

    @property
    def detection_setup(self) -> DetectionSetup:
        """What the detector and the diagnosis run on."""
        return DetectionSetup(run=self.run, plant=self.plant, reference=self.reference,
                              nominal=self.regulator.nominal, detector=self.detector,
                              diagnosis=self.diagnosis, raw=self.raw)

    @property
    def regulator_setup(self) -> RegulatorSetup:
        """What the regulator runs on."""
        return RegulatorSetup(run=self.run, plant=self.plant, reference=self.reference,
                              regulator=self.regulator, bank=self.diagnosis.bank,
                              raw=self.raw)


def load_scenario(path: str | pathlib.Path, *, overrides: Mapping[str, Any] | None = None,
                  override_sources: Mapping[str, str] | None = None) -> Scenario:
    """Read and validate the scenario file ``path``; ``overrides`` maps dotted fields to values.

    ``override_sources`` maps some of the dotted fields to where their value came from (e.g. a
    params file): an error in such a field names that source instead of the scenario file."""
    path = pathlib.Path(path)
    return parse_scenario(read_text(path), path=str(path), overrides=overrides,
                          override_sources=override_sources)


def parse_scenario(text: str, *, path: str = '<scenario>',
                   overrides: Mapping[str, Any] | None = None,
                   override_sources: Mapping[str, str] | None = None) -> Scenario:
    """Validate scenario YAML ``text``; see :func:`load_scenario`."""
    f = Fields(path)
    raw = f.mapping(parse_yaml(text, path), '', DEFAULTS)
    for dotted, value in (overrides or {}).items():
        _set_dotted(raw, dotted, value, f)
    try:
        return compose(raw, f)
    except ScenarioError as err:
        source = _override_source(err.field, override_sources or {})
        if source is None:
            raise
        raise ScenarioError(err.reason, path=source, field=err.field) from err


def compose(raw: dict, f: Fields) -> Scenario:
    """Every block of the (defaults-merged) mapping ``raw``, each by its owner; every resolved
    block goes back into ``raw``, so that the dumped scenario.yaml is fully resolved."""
    base = ScenarioBase.from_mapping(raw, f)
    plant_setup = PlantSetup.from_base(base)
    plant, failures, model = base.plant, plant_setup.failures, base.model
    regulator = RegulatorSpec.from_mapping(raw, f, plant=plant)
    detector = DetectorSpec.from_mapping(raw, f, n_outputs=model.n_outputs)
    diagnosis = DiagnosisSpec.from_mapping(raw, f, detector=detector,
                                           n_outputs=model.n_outputs, n_inputs=model.n_inputs)
    known = {e.name for e in diagnosis.bank.entries}
    for i, failure in enumerate(failures):
        if failure.bank_model and known and failure.bank_model not in known:
            raise f.error(f'failures[{i}].bank_model', f'{failure.bank_model!r} is not in the '
                          f'bank ({", ".join(sorted(known))})')
    return Scenario(run=base.run, plant=plant, failures=failures,
                    sensor_faults=plant_setup.sensor_faults, noise=plant_setup.noise,
                    reference=plant_setup.reference, regulator=regulator, detector=detector,
                    diagnosis=diagnosis, inject=inject_specs(raw, f),
                    hardware=HardwareSpec.from_mapping(raw, f, plant=plant), raw=raw)


def _override_source(field_name: str, sources: Mapping[str, str]) -> str | None:
    """The source (e.g. a params file) of the override that set ``field_name`` or a field it
    lies in, or None when the scenario file itself gave it."""
    for dotted, source in sources.items():
        if field_name == dotted or field_name.startswith((dotted + '.', dotted + '[')):
            return source
    return None


def _set_dotted(raw: dict, dotted: str, value: Any, f: Fields) -> None:
    node = raw
    parts = dotted.split('.')
    for part in parts[:-1]:
        if not isinstance(node.get(part), dict):
            node[part] = f.mapping(node.get(part), part, DEFAULTS.get(part) or {})
        node = node[part]
    node[parts[-1]] = value


def dump_scenario(scenario: Scenario) -> str:
    """YAML text of the resolved scenario (defaults and overrides applied)."""
    return yaml.safe_dump(scenario.raw, sort_keys=False)


def load_params_file(path: str | pathlib.Path) -> dict:
    """A params file for ``scripts/run.sh --params``: a YAML mapping of dotted scenario fields
    to scalars, e.g. ``{detector.threshold: 7.0e-05, diagnosis.window: 10}``.

    Raises
    ------
    fda_core.errors.FdaError
        One line naming the file: unreadable, not YAML, not such a mapping, an unknown field.
    """
    path = pathlib.Path(path)
    example = 'a params file is a mapping of dotted scenario fields to values, e.g. ' \
              '"detector.threshold: 7.0e-05"'
    data = load_params_yaml(path, if_empty=f'empty file; {example}')
    if not isinstance(data, dict):
        raise FdaError(f'{path}: {example}')
    for key, value in data.items():
        if not isinstance(key, str) or not _known_field(key, DEFAULTS):
            raise FdaError(f'{path}: {key!r} is not a scenario field')
        if not isinstance(value, (bool, int, float, str, type(None))):
            raise FdaError(f'{path}: {key}: expected a single value, got {type(value).__name__}')
    return dict(data)


def _known_field(dotted: str, defaults: dict) -> bool:
    node = defaults
    for part in dotted.split('.'):
        if not isinstance(node, dict):
            return False
        if not node:            # a free-form mapping such as plant.params
            return bool(part)
        if part not in node:
            return False
        node = node[part]
    return not isinstance(node, dict) or not node
