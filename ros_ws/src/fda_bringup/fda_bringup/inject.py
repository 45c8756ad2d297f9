"""Message loss and delay injected into a run: the ``inject:`` block of a scenario and
``scripts/run.sh --inject TOPIC:drop=F,max_delay=N[,seed=S]``.

Each injected topic gets a relay node (:mod:`fda_bringup.relay_node`) between its publisher
and the nodes that act on it: those nodes hear the topic through the relay (a node-scoped remap
to ``TOPIC_relayed``), and the recorder keeps recording what the publisher sent, so that the
bag stays complete and the plant's output tells what was applied. On the command path the
plant accepts only the relay's commands (its ``command_publisher``), and in lock-step it
re-sends y(k) soon enough that a dropped message costs a fraction of a second, not the default
resend timeout.
"""
from __future__ import annotations

import json
import pathlib
import re
from dataclasses import dataclass

from fda_core.config import Fields
from fda_core.errors import FdaError
from fda_ros.topics import COMMAND, DIAGNOSIS_STATUS, FAULT_STATUS, PLANT_OUTPUT, TYPES

# The nodes that act on each topic that can be injected (the recorder only records).
CONSUMERS = {
    PLANT_OUTPUT: ('detector', 'diagnosis', 'regulator'),
    COMMAND: ('plant', 'motor_bridge', 'bridge'),
    FAULT_STATUS: ('diagnosis', 'regulator'),
    DIAGNOSIS_STATUS: ('regulator',),
}
INJECT_DEFAULTS = {'topic': None, 'drop': 0.0, 'max_delay': 0, 'seed': 0}
MAX_DELAY = 1000            # periods, as the relay node bounds it
OPTION = re.compile(r'^(?P<topic>[A-Za-z0-9_/]+):(?P<fields>.*)$')


@dataclass(frozen=True)
class InjectSpec:
    """One relay of a run: ``topic`` loses a message with probability ``drop`` and delays the
    others by 0 .. ``max_delay`` periods (uniform), seeded by ``seed``."""

    topic: str
    drop: float          # probability in [0, 1]
    max_delay: int       # periods of the run (run.period)
    seed: int

    @property
    def relay(self) -> str:
        """Name of the relay node."""
        return 'relay_' + self.topic.replace('/', '_')

    @property
    def relayed(self) -> str:
        """The topic the consumers hear it on."""
        return f'{self.topic}_relayed'

    @classmethod
    def from_mapping(cls, value, f: Fields, name: str) -> InjectSpec:
        """The entry ``value`` of the inject list, at dotted field ``name``.

        Raises
        ------
        fda_core.errors.ScenarioError
            Naming the file and the field: an unknown key or topic, a value out of range.
        """
        raw = f.mapping(value, name, INJECT_DEFAULTS)
        topic = f.choice(raw['topic'], f'{name}.topic', tuple(CONSUMERS))
        drop = f.number(raw['drop'], f'{name}.drop', nonnegative=True)
        if drop > 1.0:
            raise f.error(f'{name}.drop', f'a probability: must be <= 1, got {drop}')
        return cls(topic=topic, drop=drop,
                   max_delay=f.integer(raw['max_delay'], f'{name}.max_delay', low=0,
                                       high=MAX_DELAY),
                   seed=f.integer(raw['seed'], f'{name}.seed', low=0, high=2**31 - 1))

    def as_mapping(self) -> dict:
        return {'topic': self.topic, 'drop': self.drop, 'max_delay': self.max_delay,
                'seed': self.seed}


def inject_specs(raw: dict, f: Fields) -> tuple:
    """The validated ``inject`` list of the scenario mapping ``raw`` (resolved back into it);
    one relay per topic."""
    items = f.items(raw.get('inject') or [], 'inject', 'mappings {topic, drop, max_delay, seed}')
    specs = tuple(InjectSpec.from_mapping(v, f, f'inject[{i}]') for i, v in enumerate(items))
    topics = [s.topic for s in specs]
    for i, topic in enumerate(topics):
        if topic in topics[:i]:
            raise f.error(f'inject[{i}].topic', f'{topic} is injected twice: one relay a topic')
    raw['inject'] = [s.as_mapping() for s in specs]
    return specs


def parse_inject_option(text: str) -> dict:
    """``TOPIC:drop=F,max_delay=N[,seed=S]`` (``run.sh --inject``) as an inject entry.

    Raises
    ------
    FdaError
        One line naming ``--inject`` and what is wrong; the values themselves are checked
        with the scenario (:func:`inject_specs`).
    """
    usage = 'expected TOPIC:drop=F,max_delay=N[,seed=S], e.g. regulator/command:drop=0.03,' \
            'max_delay=2'
    match = OPTION.match(text.strip())
    if not match:
        raise FdaError(f'--inject {text!r}: {usage}')
    entry = {'topic': match['topic']}
    for item in filter(None, match['fields'].split(',')):
        key, sep, value = item.partition('=')
        if not sep or key not in INJECT_DEFAULTS or key == 'topic':
            raise FdaError(f'--inject {text!r}: {item!r}: {usage}')
        try:
            entry[key] = float(value) if key == 'drop' else int(value)
        except ValueError:
            raise FdaError(f'--inject {text!r}: {key}: not a number: {value!r}') from None
    return entry


def merge_inject(entries: list, options: list) -> list:
    """The scenario's inject ``entries`` with the ``--inject`` ``options`` (parsed) over them:
    an option replaces the entry of its topic, or adds one."""
    by_topic = {o['topic']: o for o in options}
    kept = [e for e in entries if not (isinstance(e, dict) and e.get('topic') in by_topic)]
    return kept + list(by_topic.values())


def relay_remaps(specs, node_names) -> list[str]:
    """Node-scoped remap rules (``node:from:=to``) that put each relay of ``specs`` between
    its topic and the consumers among ``node_names``."""
    rules = []
    for spec in specs:
        rules += [f'{spec.relay}:in:={spec.topic}', f'{spec.relay}:out:={spec.relayed}']
        rules += [f'{node}:{spec.topic}:={spec.relayed}'
                  for node in CONSUMERS[spec.topic] if node in node_names]
    return rules


def relay_params(specs, node_names, *, period: float, mode: str, counts_dir: str) -> dict:
    """ROS params of the relays of ``specs`` and what the plant (or motor bridge, whichever
    of ``node_names`` is there) needs with them: on the command path it accepts the relay's
    commands; in lock-step the plant re-sends y(k) after twice the longest delay (at least
    50 ms) instead of waiting its default second.

    Returns
    -------
    dict
        node name -> {'ros__parameters': {...}}, to merge over the run's params.
    """
    params = {}
    for spec in specs:
        params[spec.relay] = {'ros__parameters': {
            'type': TYPES[spec.topic], 'drop': spec.drop, 'max_delay': spec.max_delay,
            'period': float(period), 'seed': spec.seed,
            'counts_file': str(pathlib.Path(counts_dir) / f'{spec.relay}.json')}}
    command = [s.relay for s in specs if s.topic == COMMAND]
    for node in ('plant', 'motor_bridge', 'bridge'):
        if node not in node_names:
            continue
        own = {'command_publisher': command[0]} if command else {}
        if node == 'plant' and specs and mode == 'lockstep':
            longest = max(s.max_delay for s in specs)
            own['resend_timeout'] = max(0.05, 2.0 * (longest + 1) * float(period))
        if node == 'plant' and any(s.topic == PLANT_OUTPUT for s in specs):
            # plant/output's direct subscribers are then the recorder and the relay only
            own['expected_subscribers'] = 2
        if own:
            params[node] = {'ros__parameters': own}
    return params


def inject_report(specs, counts_dir) -> list[dict]:
    """What was injected and the relays' counts (received, dropped, delayed, forwarded), for
    summary.json; a relay that left no counts file reports ``None`` counts."""
    report = []
    for spec in specs:
        path = pathlib.Path(counts_dir) / f'{spec.relay}.json'
        try:
            counts = json.loads(path.read_text())
        except (OSError, ValueError):
            counts = None
        report.append({**spec.as_mapping(), 'relay': spec.relay, 'counts': counts})
    return report
