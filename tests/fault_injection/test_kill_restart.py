"""A node of the multi-process graph killed mid-run (SIGKILL, SIGTERM), then restarted: the
plant applies the safe command while the regulator is gone and resumes when it is back, the
watchdog reports it on /diagnostics, and the recorder keeps everything."""
import math
import signal
import time

import pytest

rclpy = pytest.importorskip('rclpy')
from fi_graph import InProcess, Probe, Processes, write_scenario  # noqa: E402
from fda_msgs.msg import PlantOutput  # noqa: E402

RECORDED = {'plant/output': 'fda_msgs/msg/PlantOutput',
            'regulator/command': 'fda_msgs/msg/ControlCommand',
            'regulator/state': 'fda_msgs/msg/RegulatorState',
            'diagnosis/fault_status': 'fda_msgs/msg/FaultStatus',
            'plant/truth': 'fda_msgs/msg/PlantTruth'}
GRAPH = (('recorder', 'fda_bringup', 'recorder'), ('detector', 'fda_diagnosis', 'detector'),
         ('regulator', 'fda_regulator', 'regulator'), ('plant', 'fda_plant', 'plant'))


def steps_missing(messages, steps) -> dict:
    """{topic: how many of its steps 0..N} ``messages`` ((topic, raw) pairs) lack, for each
    RECORDED topic short of any."""
    from fda_bringup.bag import step_of
    from fda_ros.topics import FINAL_STEP_OFFSET
    got = {}
    for topic, raw in messages:
        got.setdefault(topic, set()).add(step_of(raw))
    short = {}
    for topic in RECORDED:
        n = len(set(range(steps + FINAL_STEP_OFFSET[topic] + 1)) - got.get(topic, set()))
        if n:
            short[topic] = n
    return short


def probe_messages(probe) -> list:
    """The (topic, raw) pairs the probe received."""
    return [(topic, raw) for topic, items in probe.raw.items() for _, raw in items]


def graph_params(tmp_path, scenario, steps, *, plant=None, recorder=None, bag='bag',
                 mode='lockstep'):
    from fda_bringup.graph import node_params
    params = node_params(scenario_file=str(scenario), bag=str(tmp_path / bag), steps=steps,
                         mode=mode)
    p = params['plant']['ros__parameters']
    p['expected_subscribers'] += 1       # the probe of the test listens too
    p.update({'resend_timeout': 0.05, 'command_loss_periods': 4, 'linger': 1.0, **(plant or {})})
    params['recorder']['ros__parameters'].update({'flush_period': 0.2, **(recorder or {})})
    return params


def lost_before(probe, bag_messages, before: float) -> tuple:
    """(lost, in flight): of the messages the probe received before ``before`` (monotonic s),
    per topic, those missing from the bag before the last one the bag has (lost: a hole in what
    was recorded), and those after it (in flight: a killed publisher's writer went away before
    the recorder had them, so they were never recorded)."""
    in_bag = {}
    for topic, _, raw in bag_messages:
        in_bag.setdefault(topic, set()).add(raw)
    lost = in_flight = 0
    for topic, items in probe.raw.items():
        got = [raw in in_bag.get(topic, ()) for t, raw in items if t < before]
        last = max((i for i, g in enumerate(got) if g), default=-1)
        lost += sum(not g for g in got[:last])
        in_flight += sum(not g for g in got[last + 1:])
    return lost, in_flight


def recorder_matched(probe, topics=('regulator/command', 'regulator/state',
                                    'diagnosis/fault_status')) -> bool:
    """The recorder's /diagnostics say each of ``topics`` has a matched publisher."""
    for status in probe.statuses('/recorder'):
        values = {kv.key: kv.value for kv in status.values}
        counts = dict(item.split('=') for item in values.get('publishers', '').split(', ')
                      if '=' in item)
        if all(int(counts.get(t, 0)) >= 1 for t in topics):
            return True
    return False


def start_graph(g, probe, procs) -> None:
    """Recorder, detector and regulator first; the plant once the recorder has matched their
    writers. The graph starts when plant/output is matched, and a recorder matched to a writer
    later still gets its transient-local history, but not if the writer has died by then: a
    lock-step run reaches the kill in a fraction of a second, quicker than discovery at times."""
    for name, package, executable in GRAPH[:-1]:
        procs.start(name, package, executable)
    assert g.spin(lambda: recorder_matched(probe), timeout=60.0), procs.log('recorder')
    procs.start(*GRAPH[-1])


def _alive(status) -> str:
    return {kv.key: kv.value for kv in status.values}.get('alive_publishers', '')


@pytest.mark.parametrize('sig,mode', [(signal.SIGKILL, 'lockstep'), (signal.SIGTERM, 'lockstep'),
                                      (signal.SIGKILL, 'realtime')],
                         ids=['SIGKILL-lockstep', 'SIGTERM-lockstep', 'SIGKILL-realtime'])
def test_regulator_killed_and_restarted(tmp_path, sig, mode, fault_ledger):
    from diagnostic_msgs.msg import DiagnosticStatus
    from fda_bringup.bag import read_raw
    realtime = mode == 'realtime'
    steps, kill_at = (1500, 150) if realtime else (500, 100)
    scenario = write_scenario(tmp_path, steps=steps, mode=mode, period=0.01)
    # real time: 10 periods without a command before the plant goes safe, above this VM's
    # 50-60 ms pauses (4, as in lock-step, went safe once on a pause before the kill)
    plant = {'command_loss_periods': 10} if realtime else None
    procs = Processes(tmp_path, graph_params(tmp_path, scenario, steps, mode=mode, plant=plant))
    with InProcess([]) as g:
        probe = g.add(Probe(topics=RECORDED))
        try:
            start_graph(g, probe, procs)
            assert g.spin(lambda: probe.last_step >= kill_at), procs.log('plant')
            killed_at = time.monotonic()
            kill_step = probe.last_step
            code = procs.signal('regulator', sig)
            # gone: the plant goes safe; restart once it has applied the safe command a while
            went_safe = g.spin(lambda: sum(m.command_mode == PlantOutput.SAFE
                                           for m in probe.outputs if m.step >= kill_step)
                               >= 10, timeout=30.0)
            # the plant watches liveliness too: the killed writer's lease runs out
            g.spin(lambda: any(_alive(s) == '0' for t, s in probe.diagnostics
                               if t > killed_at and 'commands from /regulator' in s.name),
                   timeout=15.0)
            restarted_at = time.monotonic()
            procs.start('regulator', 'fda_regulator', 'regulator')
            finished = g.spin(lambda: procs.procs['recorder'].poll() is not None)
            # the probe may lag behind the recorder: let it have every sample too
            g.spin(lambda: len(probe.by_step()) == steps + 1, timeout=30.0)
            g.spin(lambda: False, timeout=0.5)
        finally:
            procs.stop_all()
    messages, _, note = read_raw(tmp_path / 'bag')
    out = probe.by_step()
    modes = [out[k].command_mode for k in sorted(out) if k > 0]
    first_safe = modes.index(PlantOutput.SAFE) + 1 if PlantOutput.SAFE in modes else None
    # real time: a pause of the machine before the kill may have made the plant safe for a
    # while too (what it should do); the kill is the safe stretch from the kill step on
    if realtime and first_safe is not None and first_safe < kill_step:
        first_safe = next((k for k in sorted(out) if k >= kill_step
                           and out[k].command_mode == PlantOutput.SAFE), None)
    resumed = first_safe is not None and PlantOutput.COMMANDED in modes[first_safe:]
    # lock-step: every step between the last command before the kill and the first after the
    # restart is a safe one (the plant never advanced on anything else); real time: late
    # commands are held as well, and every sample is there (the plant kept its clock)
    gap = {m for m in modes if m != PlantOutput.COMMANDED}
    gap_ok = gap <= {PlantOutput.SAFE, PlantOutput.HELD} if realtime else gap == {
        PlantOutput.SAFE}
    complete = sorted(out) == list(range(steps + 1))
    safe_zero = all(list(out[k].u_applied) == [0.0] for k in out
                    if k > 0 and out[k].command_mode == PlantOutput.SAFE)
    nan = sum(not all(math.isfinite(v) for v in m.u_applied) for m in out.values())
    lost, in_flight = lost_before(probe, messages, killed_at)
    watch = [(t, s) for t, s in probe.diagnostics if 'commands from /regulator' in s.name]
    outage = {s.level for t, s in watch if killed_at <= t <= restarted_at + 1.0}
    liveliness = any(_alive(s) == '0' for t, s in watch if killed_at <= t)
    levels = sorted(ord(level) for level in outage)   # 0 OK, 1 WARN, 2 ERROR, 3 STALE
    recorded = sum(1 for topic, _, _ in messages if topic == 'plant/output')
    # SIGTERM is a clean stop even in the middle of a callback
    clean = sig == signal.SIGKILL or code == 0
    survived = bool(clean and finished and went_safe and resumed and safe_zero and complete
                    and gap_ok and note == '' and DiagnosticStatus.ERROR in outage
                    and liveliness)
    name = 'SIGKILL' if sig == signal.SIGKILL else 'SIGTERM'
    fault_ledger.record(
        f'regulator {name} mid-run ({mode}), restarted', survived=survived,
        lost_before_fault=lost, nan_to_actuator=nan,
        detail=f'exit {code}; safe from step {first_safe} on {modes.count(PlantOutput.SAFE)} '
        f'steps, resumed: {resumed}; /diagnostics during the outage: levels {levels}'
        + f', liveliness lost: {liveliness}'
        + f'; {len(messages)} messages in the bag, {in_flight} in flight at the kill')
    assert finished and procs.procs['recorder'].returncode == 0, procs.log('recorder')
    assert clean, procs.log('regulator')
    assert went_safe and first_safe is not None and first_safe >= kill_at
    assert complete, sorted(set(range(steps + 1)) - set(out))
    assert gap_ok and safe_zero, gap
    assert resumed and out[steps].command_mode == PlantOutput.COMMANDED
    assert DiagnosticStatus.ERROR in outage and lost == 0 and nan == 0
    assert note == '' and recorded >= steps + 1
    assert liveliness, [(s.level, s.message, _alive(s)) for _, s in watch]


@pytest.mark.parametrize('sig', [signal.SIGKILL, signal.SIGTERM], ids=['SIGKILL', 'SIGTERM'])
def test_recorder_killed_mid_run_loses_nothing_it_committed(tmp_path, sig, fault_ledger):
    """SIGKILL: the bag is read up to its last complete chunk, which holds at least everything
    the recorder had logged as committed, byte for byte what the probe received; SIGTERM: the
    bag is finalized with every message the recorder says it received. The restarted recorder
    records the rest (transient-local history included) and the two bags cover the run."""
    import re

    from fda_bringup.bag import read_raw, step_of
    steps, kill_at = 700, 250
    scenario = write_scenario(tmp_path, steps=steps)
    procs = Processes(tmp_path, graph_params(tmp_path, scenario, steps,
                                             plant={'linger': 20.0}))
    debug = ['--log-level', 'recorder:=debug']
    with InProcess([]) as g:
        probe = g.add(Probe(topics=RECORDED))
        try:
            for name, package, executable in GRAPH:
                procs.start(name, package, executable, debug if name == 'recorder' else ())
            assert g.spin(lambda: probe.last_step >= kill_at), procs.log('plant')
            killed_at = time.monotonic()
            # the probe is the ground truth: it keeps spinning while the recorders stop and
            # record, or messages waiting in its reader (depth 1000 per topic) are dropped
            # under load and the bag holds messages the probe "never saw"
            old = procs.procs['recorder']
            old.send_signal(sig)
            g.spin(lambda: old.poll() is not None, timeout=30)
            code = old.wait(timeout=5)
            new = procs.start('recorder', 'fda_bringup', 'recorder',
                              ['-p', f'bag:={tmp_path / "bag2"}'])
            plant_done = g.spin(lambda: probe.last_step >= steps)
            finished = g.spin(lambda: new.poll() is not None) and new.returncode == 0
            # the ground truth complete before it judges (the plant lingers, so every writer
            # is still there to repair a gap in one of the probe's reliable readers)
            probe_complete = g.spin(lambda: not steps_missing(probe_messages(probe), steps),
                                    timeout=30)
        finally:
            procs.stop_all()
    assert probe_complete, f'the probe lacks steps: {steps_missing(probe_messages(probe), steps)}'
    log = procs.log('recorder')
    first, types, note = read_raw(tmp_path / 'bag')
    second, _, note2 = read_raw(tmp_path / 'bag2')
    if sig == signal.SIGKILL:
        committed = [int(n) for n in re.findall(r'bag: (\d+) messages committed', log)]
        claimed = max(committed, default=0)
    else:
        received = re.findall(r'bag finalized: (\d+) messages', log)
        claimed = int(received[-1]) if received else -1
    # every recovered message is one the probe got too, byte for byte (ground truth aside)
    seen = set(probe_messages(probe))
    foreign = [(topic, step_of(raw)) for topic, _, raw in first
               if topic in RECORDED and (topic, raw) not in seen]
    lost = max(0, claimed - len(first))
    # the two bags together hold every step of every topic
    missing = sum(steps_missing([(t, raw) for t, _, raw in first + second], steps).values())
    name = 'SIGKILL' if sig == signal.SIGKILL else 'SIGTERM'
    survived = bool(finished and plant_done and claimed > 0 and lost == 0 and not foreign
                    and missing == 0 and note2 == '')
    fault_ledger.record(
        f'recorder {name} mid-run, restarted', survived=survived, lost_before_fault=lost,
        detail=f'exit {code}; {len(first)} messages back from the killed bag '
        f'({"truncated" if note else "finalized"}), recorder claimed {claimed}; '
        f'restarted bag {len(second)}; {missing} steps missing from both')
    assert claimed > 0, log
    assert lost == 0 and not foreign, (
        f'{len(foreign)} recorded, not received: {foreign[:10]}; the probe got '
        f'{ {t: len(items) for t, items in probe.raw.items()} }')
    if sig == signal.SIGKILL:
        assert 'recovered' in note
    else:
        assert note == '' and (tmp_path / 'bag' / 'metadata.yaml').is_file()
        assert len(first) == claimed
    assert finished and plant_done and note2 == '' and missing == 0
    assert killed_at
