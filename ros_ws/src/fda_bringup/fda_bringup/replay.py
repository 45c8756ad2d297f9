"""Bag replay into a live graph: ``scripts/replay.sh BAG [--rate X | --lockstep] ...``.

Republishes recorded topics from the bag's raw CDR (the bag's own message types), so live
detector and diagnosis nodes can be exercised on recorded data. ``--lockstep`` keeps the step
semantics: the samples of step k go out once the live nodes have answered step k-1, so a replayed
diagnosis gives the same status sequence as the original run (``--live`` starts the detector
and diagnosis nodes in this process and ``--compare`` checks exactly that).
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

import rclpy
from fda_core.errors import FdaError, command_exit
from fda_core.progress import Progress
from fda_diagnosis.detector_node import DetectorNode
from fda_diagnosis.diagnosis_node import DiagnosisNode
from fda_ros.endpoints import publisher, subscription
from fda_ros.executor import make_executor
from fda_ros.node_main import check_dds_profile
from fda_ros.qos import RELIABLE
from fda_ros.topics import TYPES
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from .bag import BagReadError, message_class, read_raw, step_of

DEFAULT_TOPICS = ('plant/output',)


def parse_args(argv):
    ap = argparse.ArgumentParser(prog='replay.sh', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('bag', help='a run folder, its bag/ folder or the .mcap file')
    how = ap.add_mutually_exclusive_group()
    how.add_argument('--rate', type=float, default=1.0,
                     help='replay speed relative to the recording (default 1)')
    how.add_argument('--lockstep', action='store_true',
                     help='step k only after the live nodes answered step k-1 (see --await)')
    ap.add_argument('--topics', nargs='+', default=list(DEFAULT_TOPICS),
                    help='recorded topics to republish (default: plant/output)')
    ap.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                    help='publish recorded topic FROM under the name TO')
    ap.add_argument('--await', dest='await_topics', nargs='+', default=None,
                    help='lock-step: topics whose step-k message releases step k+1 (default: '
                    'diagnosis/status if the bag has it, else diagnosis/fault_status)')
    ap.add_argument('--live', action='store_true',
                    help='start the detector (and diagnosis) nodes here, from the run folder\'s '
                    'scenario.yaml or --scenario')
    ap.add_argument('--scenario', default=None, help='scenario for --live')
    ap.add_argument('--compare', action='store_true',
                    help='with --live --lockstep: compare the live statuses with the recorded')
    ap.add_argument('--timeout', type=float, default=120.0, help='give up after this long (s)')
    args = ap.parse_args(argv)
    if args.compare and not (args.live and args.lockstep):
        ap.error('--compare needs --live --lockstep (the step-by-step comparison)')
    remaps = {}
    for item in args.remap:
        if ':=' not in item:
            ap.error(f'--remap {item!r}: expected FROM:=TO')
        a, b = item.split(':=', 1)
        remaps[a.strip('/')] = b
    args.remaps = remaps
    return args


class Replay:
    """The messages to republish, grouped for lock-step (by step) or timed (by stamp)."""

    def __init__(self, path, topics) -> None:
        messages, self.types, self.note = read_raw(path)
        missing = [t for t in topics if t not in self.types]
        if missing:
            raise BagReadError(f'{path}: the bag has no topic {missing[0]!r} '
                               f'(it has: {", ".join(sorted(self.types))})')
        self.topics = list(topics)
        self.messages = [(t, ts, raw) for t, ts, raw in messages if t in self.topics]
        self.recorded_types = self.types
        self.all_messages = messages

    def by_step(self) -> list:
        """[(step, [(topic, raw), ...])] in step order; a re-sent duplicate is kept once.
        A lock-step replay needs every step: a gap (a bag with a step missing) is refused."""
        steps: dict[int, list] = {}
        seen = set()
        for topic, _, raw in self.messages:
            k = step_of(raw)
            if (topic, k) in seen:
                continue
            seen.add((topic, k))
            steps.setdefault(k, []).append((topic, raw))
        ordered = sorted(steps.items())
        for topic in self.topics:
            have = sorted(k for (t, k) in seen if t == topic)
            missing = sorted(set(range(have[0], have[-1] + 1)) - set(have)) if have else []
            if missing:
                raise BagReadError(f'{topic} has no step {missing[0]} (of {len(missing)} '
                                   'missing): a lock-step replay needs every step')
        return ordered


def run(args) -> int:
    """Republish the bag's topics into the live graph (lock-step or timed), optionally with the
    live nodes and the comparison; returns the exit code (0; 1 if stuck, timed out or
    different from the recording; 130 if interrupted)."""
    check_dds_profile()
    replay = Replay(args.bag, args.topics)
    if replay.note:
        print(f'[replay] {replay.note}', file=sys.stderr)
    steps = replay.by_step() if args.lockstep else None   # refuses a gap before starting
    recorded_status = 'diagnosis/status' in replay.types
    awaits = args.await_topics or (['diagnosis/status'] if recorded_status
                                   else ['diagnosis/fault_status'])
    rclpy.init(args=['--ros-args'] + _live_params(args) if args.live else None)
    nodes, executor = [], None
    try:
        node = Node('replay', start_parameter_services=False)
        nodes.append(node)
        pubs = {t: publisher(node, message_class(replay.types[t]), args.remaps.get(t, t),
                             RELIABLE) for t in replay.topics}
        compared = 'diagnosis/status' if recorded_status else 'diagnosis/fault_status'
        if args.compare and compared not in awaits:
            awaits.append(compared)
        answers = Answers(awaits, compared if args.compare else None)
        if args.lockstep:
            for t in awaits:
                subscription(node, message_class(_type_of(t)), t, answers.callback(t), raw=True)
        if args.live:
            nodes += _live_nodes(args, recorded_status)
        executor = make_executor()
        for n in nodes:
            executor.add_node(n)
        # every live consumer must be listening before the first sample (a reliable,
        # transient-local publisher then never loses one)
        wanted = 1 if args.lockstep or args.live else 0
        if not _await_subscribers(executor, pubs, wanted, time.monotonic() + args.timeout):
            print('error: no subscriber for the replayed topics', file=sys.stderr)
            return 1
        if args.lockstep:
            count = _publish_in_lockstep(executor, pubs, steps, answers, awaits, args.timeout)
            if count is None:
                return 1
        else:
            count = _publish_timed(executor, pubs, replay.messages, args.rate)
        print(f'[replay] republished {count} messages of {", ".join(replay.topics)}'
              + (' in lock-step' if args.lockstep else f' at {args.rate:g}x'))
        if args.compare:
            return _compare(replay, answers.live, compared)
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        if executor is not None:   # before the nodes: its wait set refers to their entities
            executor.shutdown()
        for n in reversed(nodes):
            n.destroy_node()
        rclpy.try_shutdown()


class Answers:
    """The last step each awaited topic has answered (-1: none yet) and, when a topic is
    compared, its live messages (raw CDR) by step."""

    def __init__(self, awaits: list[str], compared: str | None) -> None:
        self.answered: dict[str, int] = {t: -1 for t in awaits}
        self.compared = compared
        self.live: dict[int, object] = {}

    def callback(self, topic: str):
        """The raw-message callback of the subscription to ``topic``."""
        def cb(raw) -> None:
            k = step_of(raw)
            self.answered[topic] = max(self.answered[topic], k)
            if topic == self.compared:
                self.live[k] = raw
        return cb


def _await_subscribers(executor, pubs: dict, wanted: int, deadline: float) -> bool:
    """Spin until every publisher of ``pubs`` has ``wanted`` subscribers; False if the
    monotonic ``deadline`` (s) passes first."""
    while any(p.get_subscription_count() < wanted for p in pubs.values()):
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            return False
    return True


def _publish_in_lockstep(executor, pubs: dict, steps: list, answers: Answers,
                         awaits: list[str], timeout: float) -> int | None:
    """Publish step k (``steps`` of :meth:`Replay.by_step`) once every topic of ``awaits``
    answered step k-1; the number of messages published, None (after an error line) if a step
    is not answered within ``timeout`` s."""
    count = 0
    with Progress(len(steps), desc='replay', unit='step') as shown:
        for k, items in steps:
            for topic, raw in items:
                pubs[topic].publish(raw)
                count += 1
            deadline = time.monotonic() + timeout   # per step: answered or stuck
            while any(answers.answered[t] < k for t in awaits):
                executor.spin_once(timeout_sec=0.05)
                if time.monotonic() > deadline:
                    print(f'error: step {k} not answered on {awaits} in time', file=sys.stderr)
                    return None
            shown.update()
    return count


def _publish_timed(executor, pubs: dict, messages: list, rate: float) -> int:
    """Publish ``messages`` ((topic, stamp ns, raw)) at their recorded pace divided by
    ``rate``, then spin 0.5 s for the answers; the number of messages published."""
    count = 0
    t0 = messages[0][1] if messages else 0
    start = time.monotonic()
    with Progress(len(messages), desc='replay', unit='message') as shown:
        for topic, ts, raw in messages:
            due = start + (ts - t0) * 1e-9 / rate
            while time.monotonic() < due:
                executor.spin_once(timeout_sec=max(0.0, min(0.01, due - time.monotonic())))
            pubs[topic].publish(raw)
            count += 1
            shown.update()
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    return count


def _type_of(topic: str) -> str:
    return TYPES[topic]


def _scenario_file(args) -> str:
    if args.scenario:
        return str(pathlib.Path(args.scenario).resolve())
    bag = pathlib.Path(args.bag).resolve()
    for folder in (bag, bag.parent, bag.parent.parent):
        if (folder / 'scenario.yaml').is_file():
            return str(folder / 'scenario.yaml')
    raise BagReadError(f'{args.bag}: no scenario.yaml next to the bag; give --scenario')


def _live_params(args) -> list:
    scenario = _scenario_file(args)
    return ['-p', f'scenario:={scenario}']


def _live_nodes(args, recorded_status: bool) -> list:
    nodes = [DetectorNode()]
    if recorded_status:
        nodes.append(DiagnosisNode())
    return nodes


def _compare(replay: Replay, live: dict, topic: str) -> int:
    """Compare the live nodes' answers with the recorded ones, step by step: the status and
    matched model of the diagnosis, or the alarm and metric of the detector."""

    diagnosis = topic == 'diagnosis/status'
    cls = message_class(_type_of(topic))
    recorded = {}
    for t, _, raw in replay.all_messages:
        if t == topic:
            recorded.setdefault(step_of(raw), raw)
    if not recorded:
        print(f'[replay] the bag holds no {topic} to compare with', file=sys.stderr)
        return 1

    def key(m):
        return (m.status, m.matched_model) if diagnosis else (
            m.alarm, m.first_alarm_step, repr(m.metric))
    diffs = []
    for k, raw in sorted(recorded.items()):
        b = live.get(k)
        if b is None or key(deserialize_message(raw, cls)) != key(deserialize_message(b, cls)):
            diffs.append(k)
    what = 'diagnosis status' if diagnosis else 'fault status (alarm, metric)'
    print(f'[replay] {what}: {len(recorded) - len(diffs)} of {len(recorded)} steps equal to '
          'the recording' + (f'; first difference at step {diffs[0]}' if diffs else ''))
    return 0 if not diffs else 1


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    # a damaged bag, a bad --scenario: one line
    return command_exit(run, args, errors=(BagReadError, FdaError))


if __name__ == '__main__':
    sys.exit(main())
