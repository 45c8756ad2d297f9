"""The pure cores behind the graph-level faults: command loss and the safe command, actuator
limits against absurd commands, the publisher check, the relay's seeded schedule."""
import math

import numpy as np
import pytest
from fda_bringup.relay import DelayLine, RelaySchedule
from fda_bringup.scenario import load_scenario
from fda_core.codes import MODE_COMMANDED, MODE_HELD, MODE_NO_COMMAND, MODE_SAFE
from fda_plant.build import make_plant
from fda_plant.loop import PlantLoop
from fda_plant.safety import CommandSources, PendingCommands


def _plant(tmp_path, u_max=2.0):
    path = tmp_path / 's.yaml'
    path.write_text(f'steps: 200\nplant: {{u_limits: [-{u_max}, {u_max}]}}\n')
    return make_plant(load_scenario(path).plant_setup)


@pytest.mark.parametrize('safe', ['zero', 'hold'])
def test_real_time_loss_applies_the_safe_command_within_two_periods_and_resumes(
        tmp_path, safe, fault_ledger):
    n = 5
    loop = PlantLoop(_plant(tmp_path), steps=200, realtime=True, period=0.01, loss_periods=n,
                     safe=safe)
    assert loop.last_sample.command_mode == MODE_NO_COMMAND
    modes, safe_u = [], []
    for k in range(10):                       # commands come
        loop.on_command(k, [0.7])
        modes.append(loop.on_tick().command_mode)
    for _ in range(20):                       # commands stop for 20 periods
        sample = loop.on_tick()
        modes.append(sample.command_mode)
        if sample.command_mode == MODE_SAFE:
            safe_u.append(float(sample.u_applied[0]))
    for k in range(30, 40):                   # and come back
        loop.on_command(k, [0.3])
        modes.append(loop.on_tick().command_mode)
    lost = modes[10:30]
    assert lost[:n] == [MODE_HELD] * n             # up to N periods: the last command held
    first_safe = lost.index(MODE_SAFE)
    assert first_safe <= n + 1                # more than N periods: safe within 2 periods
    assert set(lost[first_safe:]) == {MODE_SAFE}
    assert modes[30:] == [MODE_COMMANDED] * 10     # resumed at once
    assert loop.safe_steps == 20 - n and loop.losses == 1 and loop.resumes == 1
    expected = 0.0 if safe == 'zero' else 0.7
    fault_ledger.record(f'core: real-time command loss ({safe})',
                        survived=first_safe <= n + 1 and modes[30] == MODE_COMMANDED,
                        detail=f'N={n}: first safe tick {first_safe + 1} after the loss, '
                        f'safe u={expected}')
    assert safe_u == [expected] * (20 - n)    # the safe samples applied the safe command


def test_lockstep_loss_counts_silent_periods_and_never_before_the_first_command(tmp_path):
    loop = PlantLoop(_plant(tmp_path), steps=200, realtime=False, loss_periods=3, safe='zero')
    for _ in range(50):                       # start-up: the graph is still connecting
        assert loop.on_silent_period() is None
    assert loop.step == 0 and loop.safe_steps == 0
    assert loop.on_command(0, [1.5]).command_mode == MODE_COMMANDED
    assert [loop.on_silent_period() for _ in range(3)] == [None] * 3
    sample = loop.on_silent_period()
    assert sample.command_mode == MODE_SAFE and sample.step == 2 and sample.command_step == -1
    assert list(sample.u_applied) == [0.0]
    assert loop.on_silent_period().step == 3   # one safe step per further period
    assert loop.on_command(2, [1.0]) is None   # late command of an old step: stale
    back = loop.on_command(3, [1.0])
    assert back.command_mode == MODE_COMMANDED and list(back.u_applied) == [1.0]
    assert (loop.safe_steps, loop.losses, loop.resumes) == (2, 1, 1)


def test_lockstep_without_loss_is_unchanged(tmp_path):
    # the same commands through a loop with and without the loss machinery: same samples
    a = PlantLoop(_plant(tmp_path), steps=50, realtime=False)
    b = PlantLoop(_plant(tmp_path), steps=50, realtime=False, loss_periods=2, safe='hold')
    for k in range(50):
        u = [math.sin(0.3 * k)]
        sa, sb = a.on_command(k, u), b.on_command(k, u)
        np.testing.assert_array_equal(sa.y, sb.y)
        np.testing.assert_array_equal(sa.u_applied, sb.u_applied)


ABSURD = [math.nan, math.inf, -math.inf, 1e300, -1e300, 3.0, -2.5, 5e-324, -0.0]


def test_no_non_finite_or_out_of_limit_input_reaches_the_actuator(tmp_path, fault_ledger):
    loop = PlantLoop(_plant(tmp_path, u_max=2.0), steps=200, realtime=False)
    applied = []
    for k, u in enumerate(ABSURD * 5):
        applied.append(float(loop.on_command(k, [u]).u_applied[0]))
    bad = sum(not (math.isfinite(v) and -2.0 <= v <= 2.0) for v in applied)
    fault_ledger.record('core: absurd commands (NaN, inf, 1e300)', survived=bad == 0,
                        nan_to_actuator=sum(not math.isfinite(v) for v in applied),
                        detail=f'{len(applied)} commands, all applied within [-2, 2]')
    assert bad == 0
    assert applied[:5] == [0.0, 0.0, 0.0, 2.0, -2.0]   # non-finite -> 0, huge -> the limit


def test_bridge_clamps_absurd_commands_too():
    from fda_plant.bridge import BridgeConfig, MotorBridge
    bridge = MotorBridge(BridgeConfig(v_min=-12.0, v_max=12.0, rate_limit=0.0), start_s=0.0)
    sent = [bridge.command(u, 0.01 * i) for i, u in enumerate(ABSURD)]
    assert all(math.isfinite(v) and -12.0 <= v <= 12.0 for v in sent)


def test_command_sources_accept_only_the_configured_node():
    graph = {b'r' * 16: '/regulator', b'f' * 16: '/flooder'}
    pending = {b'n' * 16}
    sources = CommandSources('/regulator', lambda gid: None if gid in pending else graph[gid])
    assert sources.accept(b'r' * 16)
    assert not sources.accept(b'f' * 16) and not sources.accept(b'f' * 16)
    assert not sources.accept(b'n' * 16)       # not yet in the graph: rejected, asked again
    pending.clear()
    graph[b'n' * 16] = '/regulator'            # discovery caught up: a restarted regulator
    assert sources.accept(b'n' * 16)
    assert (sources.foreign, sources.unknown, sources.foreign_nodes) == (2, 1, {'/flooder'})
    assert CommandSources('', lambda gid: None).accept(b'x' * 16)   # no check configured


def test_a_command_of_a_publisher_still_being_discovered_waits_for_its_verdict():
    # The regulator's first command can arrive before discovery names its node: it is held,
    # applied once the graph knows it, and only a publisher never named is dropped (counted
    # apart from the foreign ones).
    graph = {b'f' * 16: '/flooder'}
    sources = CommandSources('/regulator', graph.get)
    pending = PendingCommands(sources, timeout=1.0, size=3)
    assert sources.verdict(b'r' * 16) is None
    pending.hold('u(0)', b'r' * 16, now=0.0)
    pending.hold('foreign', b'f' * 16, now=0.1)   # known and foreign: refused on resolve
    pending.hold('never named', b'x' * 16, now=0.2)
    assert pending.resolve(now=0.5) == [] and len(pending) == 2
    assert sources.foreign == 1
    graph[b'r' * 16] = '/regulator'              # discovery caught up
    assert pending.resolve(now=0.6) == ['u(0)']
    assert (sources.foreign, sources.unknown, len(pending)) == (1, 0, 1)
    assert pending.resolve(now=1.3) == []        # 1.1 s after it came: dropped, unverified
    assert (sources.foreign, sources.unknown, len(pending)) == (1, 1, 0)
    for i in range(4):                           # beyond ``size``: the oldest is dropped
        pending.hold(i, b'x' * 16, now=2.0)
    assert len(pending) == 3 and sources.unknown == 2


@pytest.mark.parametrize('drop', [0.01, 0.10])
def test_relay_schedule_is_seeded_and_drops_the_fraction(drop):
    fates = [RelaySchedule(drop=drop, max_delay=3, seed=7) for _ in range(2)]
    a = [fates[0].fate() for _ in range(20000)]
    assert a == [fates[1].fate() for _ in range(20000)]       # same seed, same fates
    dropped = sum(f is None for f in a) / len(a)
    assert abs(dropped - drop) < 0.25 * drop + 0.003
    assert {f for f in a if f is not None} == {0, 1, 2, 3}
    c = fates[0].counts
    assert c.received == 20000 and c.dropped == sum(f is None for f in a)


def test_delay_line_releases_in_due_order():
    line = DelayLine()
    for due, item in ((0.3, 'c'), (0.1, 'a'), (0.2, 'b'), (0.1, 'a2')):
        line.push(due, item)
    assert line.pop_due(0.05) == []
    assert line.pop_due(0.2) == ['a', 'a2', 'b']
    assert line.pop_due(1.0) == ['c'] and len(line) == 0
