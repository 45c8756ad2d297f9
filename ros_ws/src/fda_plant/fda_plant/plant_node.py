"""Plant node: publishes y(k) and applies the regulator's u(k), lock-step or in real time.

Safety (see docs/scenarios.md, "Plant-side safety"): commands are applied only from the node
``command_publisher`` (each message's publisher gid is checked against the graph; others are
rejected and counted in PlantOutput.foreign_commands); every input is made finite and held in
the scenario's plant.u_limits; after ``command_loss_periods`` periods without a command the
safe command is applied until commands return (PlantOutput.command_mode SAFE). A watchdog
(QoS deadline and liveliness events on the commands, plus a start-up timer) reports the
regulator on /diagnostics as '<plant>: commands from <regulator>': STALE when its commands
are late or it is not alive, ERROR when the safe command is applied or none ever came.
"""
from __future__ import annotations

import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticStatus
from fda_core.config import MODES
from fda_msgs.msg import ControlCommand, PlantOutput, PlantTruth
from fda_ros.endpoints import copy_fields, publisher, stamp
from fda_ros.health import first_rule, health_reporter
from fda_ros.node_main import run_node
from fda_ros.parameters import SCENARIO, Param, declare_node_setup
from fda_ros.qos import command_qos
from fda_ros.topics import COMMAND, PLANT_OUTPUT, PLANT_TRUTH
from fda_ros.verified import VerifiedSubscription, node_of_gid, qualified_node_name
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node

from .build import make_plant
from .loop import PlantLoop, Sample
from .safety import SAFE_COMMANDS, CommandSources, PendingCommands
from .spec import PlantSetup

# the scenario blocks the plant runs on besides plant: (read-only parameters, prefixed)
PLANT_BLOCKS = ('failures', 'sensor_faults', 'noise')

# PlantOutput fields taken as they are from the loop's Sample
SAMPLE_FIELDS = ('step', 'command_step', 'deadline_misses', 'late_ticks', 'final', 'command_mode',
                 'safe_steps')

PARAMS = (
    SCENARIO,
    Param('mode', '', 'lockstep or realtime; empty: the scenario\'s mode',
          choices=('',) + MODES),
    Param('period', 0.0, 'real-time sampling period (s); 0: the scenario\'s period',
          low=0.0, high=3600.0),
    Param('expected_subscribers', 2, 'subscribers of plant/output to wait for before step 0',
          low=0, high=100),
    Param('resend_timeout', 1.0, 'lock-step: publish y(k) again when no command came (s)',
          low=0.01, high=3600.0),
    Param('linger', 2.0, 'after the last sample, keep serving this long, then exit (s)',
          low=0.0, high=3600.0),
    Param('command_publisher', 'regulator',
          'node whose commands are applied (relative to the plant\'s namespace, or absolute); '
          'commands of any other publisher are rejected and counted; empty: no check'),
    Param('command_loss_periods', 10,
          'periods without a command after which the safe command is applied (real time: '
          'ticks; lock-step: resend_timeout periods); 0: never', low=0, high=1_000_000),
    Param('safe_command', 'zero',
          'input applied while commands are lost: zero (0 within the actuator limits) or hold '
          '(the last command from the regulator)', choices=SAFE_COMMANDS),
    Param('verify_timeout', 2.0,
          'how long a command may wait for discovery to name its publisher before it is '
          'dropped as unverified (s)', low=0.0, high=3600.0),
    Param('startup_timeout', 10.0,
          'watchdog: no command within this long after start-up is an ERROR on /diagnostics (s)',
          low=0.01, high=3600.0),
)


class PlantNode(Node):
    """Thin wrapper of :class:`fda_plant.loop.PlantLoop`."""

    def __init__(self) -> None:
        super().__init__('plant')
        p, setup = declare_node_setup(self, PARAMS, PlantSetup.load, block='plant',
                                      also=PLANT_BLOCKS)
        mode = p['mode'] or setup.run.mode
        self.period = p['period'] or setup.run.period
        self.loop = PlantLoop(make_plant(setup), steps=setup.run.steps,
                              realtime=mode == 'realtime', period=self.period,
                              loss_periods=p['command_loss_periods'], safe=p['safe_command'])
        self.dt = setup.plant.dt
        self.expected_subscribers = p['expected_subscribers']
        self.resend_timeout = p['resend_timeout']
        self.linger = p['linger']
        self.finished = False
        self.resends = 0
        self._msg = PlantOutput()
        self._msg.dt = self.dt
        self.output_pub = publisher(self, PlantOutput, PLANT_OUTPUT)
        self.truth_pub = publisher(self, PlantTruth, PLANT_TRUTH)
        self._truth = PlantTruth()
        self.n_inputs = self.loop.plant.model.n_inputs
        self.nonfinite_commands = 0     # NaN/inf inputs, replaced before the actuator
        # The watchdog's deadline: the loss period itself (lock-step: the re-send timeout).
        lock_period = self.period if mode == 'realtime' else self.resend_timeout
        self.watch_deadline = max(1, p['command_loss_periods']) * lock_period
        # QoS deadline and liveliness events (see command_qos) only report: what the actuator
        # gets follows the loop's own period count.
        self.command_sub = VerifiedSubscription(
            self, ControlCommand, COMMAND, self.on_command,
            command_qos(deadline=self.watch_deadline, lease=2.0),
            event_callbacks=SubscriptionEventCallbacks(
                deadline=self.on_deadline_missed, liveliness=self.on_liveliness,
                use_default_callbacks=False))
        self.add_waitable(self.command_sub)
        self.sources = CommandSources(qualified_node_name(self, p['command_publisher']),
                                      node_of_gid(self, self.command_sub.topic_name))
        self.pending = PendingCommands(self.sources, timeout=p['verify_timeout'])
        self.watch = {'deadline_missed': 0, 'liveliness_changes': 0, 'alive': 0,
                      'late': False, 'startup_missed': False, 'publishers': 0}
        self._startup_timer = self.create_timer(p['startup_timeout'], self.on_startup_timeout)
        self._reported = (0, 0)          # (losses, resumes) already logged
        self._started = False
        self._last_progress = None
        self._poll = self.create_timer(0.01, self.on_poll)
        health_reporter(self, self._health)
        self._publish_watch = health_reporter(
            self, self._watch_health,
            name=f'commands from {self.sources.allowed or "any publisher"}',
            hardware_id=self.sources.allowed)
        self._tick = None
        self._t0 = None
        self.get_logger().info(f'scenario {setup.run.name}: {setup.run.steps} steps, {mode}'
                               + (f' at {1.0 / self.period:g} Hz' if mode == 'realtime' else ''))

    def _health(self) -> tuple:
        sample = self.loop.last_sample
        misses = self.loop.deadline_misses
        clipped = self.loop.plant.state_clipped
        level = DiagnosticStatus.WARN if misses or clipped else DiagnosticStatus.OK
        message = (f'step {sample.step}' + (f', {misses} deadline misses' if misses else '')
                   + (f', held at the state limit on {clipped} steps' if clipped else ''))
        return level, message, {'step': sample.step, 'deadline_misses': misses,
                                'state_clipped': clipped}

    def on_poll(self) -> None:
        now = self.get_clock().now()
        if len(self.pending):
            for msg in self.pending.resolve(time.monotonic()):
                self.apply_command(msg)
        publishers = self.command_sub.get_publisher_count()
        if publishers != self.watch['publishers']:
            # a regulator that stopped cleanly (or whose participant lease ran out) is unmatched
            self.watch['publishers'] = publishers
            self._publish_watch()
        if not self._started:
            # Step 0 goes out only once every consumer listens, so no sample is lost.
            if (self.output_pub.get_subscription_count() >= self.expected_subscribers
                    and self.command_sub.get_publisher_count() >= 1):
                self._started = True
                self._last_progress = now
                self.publish(self.loop.last_sample)
            return
        # Lock-step, or real-time before its first tick: re-send y(k) when no command came.
        # Step 0 is re-sent quickly: at start-up the detector-regulator link may still be
        # matching, and a sample published before a match is lost.
        timeout = min(self.resend_timeout, 0.1) if self.loop.step == 0 else self.resend_timeout
        if (self._tick is None and not self.loop.done
                and (now - self._last_progress).nanoseconds * 1e-9 > timeout):
            self._last_progress = now
            # One lock-step period without the command: after command_loss_periods of them
            # the plant advances on the safe command instead of waiting.
            sample = self.loop.on_silent_period()
            if sample is not None:
                self.publish(sample)
                return
            # A lost sample would stall the lock-step chain; consumers ignore duplicates.
            self.resends += 1
            self.publish(self.loop.last_sample)

    def on_command(self, msg: ControlCommand, gid: bytes | None = None) -> None:
        # gid None: called directly, not from DDS (tests); every DDS message brings its gid
        verdict = self.pending.admit(msg, gid, time.monotonic())
        if verdict is None:
            return   # its publisher is still being discovered: held until the graph names it
        if not verdict:
            if self.sources.rejected == 1 or self.sources.rejected % 1000 == 0:
                self.get_logger().warn(
                    f'{self.sources.rejected} commands rejected: publisher not '
                    f'{self.sources.allowed} ({", ".join(sorted(self.sources.foreign_nodes))})')
                self._publish_watch()
            return
        self.apply_command(msg)

    def apply_command(self, msg: ControlCommand) -> None:
        """A command of the configured regulator: into the loop."""
        if not self._started:
            # no y(0) is out yet, so no regulator has answered one: not a command of this run
            self.loop.stale_commands += 1
            return
        if not all(math.isfinite(v) for v in msg.u):
            self.nonfinite_commands += 1  # the core replaces them before the actuator
        if self.watch['late']:
            self.watch['late'] = False
            self._publish_watch()
        malformed = self.loop.malformed_commands
        sample = self.loop.on_command(msg.step, msg.u)
        if self.loop.malformed_commands != malformed:
            self.get_logger().warn(f'command of step {msg.step} rejected: {len(msg.u)} inputs, '
                                   f'the plant has {self.n_inputs}', throttle_duration_sec=5.0)
        if self.loop.realtime and self._tick is None and self.loop.has_pending:
            # The whole chain answered step 0: from here on the plant keeps its own time.
            self._tick = self.create_timer(self.period, self.on_tick)
        if sample is not None:
            self._last_progress = self.get_clock().now()
            self.publish(sample)

    def on_tick(self) -> None:
        sample = self.loop.on_tick(time.monotonic())
        if sample is not None:
            self.publish(sample)
        if self.loop.done and self._tick is not None:
            self._tick.cancel()

    # -- watchdog --------------------------------------------------------------------------
    def on_deadline_missed(self, event) -> None:
        # Fires only after a first command; the start-up timer covers the time before.
        self.watch['deadline_missed'] = event.total_count
        if not self.loop.done and not self.watch['late']:
            self.watch['late'] = True
            self._publish_watch()

    def on_liveliness(self, event) -> None:
        self.watch['liveliness_changes'] += 1
        self.watch['alive'] = event.alive_count
        if not self.loop.done:
            if event.alive_count == 0:
                self.get_logger().warn('regulator commands: no live publisher (liveliness lost)')
            self._publish_watch()

    def on_startup_timeout(self) -> None:
        self._startup_timer.cancel()
        if not self.loop.commanded:
            self.watch['startup_missed'] = True
            self.get_logger().error(f'no command from {self.sources.allowed or "any publisher"} '
                                    'since start-up')
            self._publish_watch()

    def _watch_health(self) -> tuple:
        loop, src, w = self.loop, self.sources, self.watch
        level, message = first_rule((
            (loop.in_safe, DiagnosticStatus.ERROR,
             f'commands lost: safe command ({loop.safe}) applied on {loop.safe_steps} steps'),
            (not loop.commanded and w['startup_missed'], DiagnosticStatus.ERROR,
             'no command since start-up'),
            (w['alive'] == 0 and w['liveliness_changes'] and not loop.done,
             DiagnosticStatus.STALE, 'no live command publisher (liveliness)'),
            (w['publishers'] == 0 and loop.commanded and not loop.done,
             DiagnosticStatus.STALE, 'no command publisher matched'),
            (w['late'], DiagnosticStatus.STALE,
             f'no command for more than {self.watch_deadline:g} s (deadline missed)'),
            (src.rejected or src.unknown or loop.malformed_commands, DiagnosticStatus.WARN,
             f'{src.rejected} commands from other publishers rejected, {src.unknown} of '
             f'unverified publishers dropped, {loop.malformed_commands} malformed'),
        ), (DiagnosticStatus.OK, f'commands at step {loop.step}'))
        return level, message, {
            'step': loop.step, 'safe': loop.in_safe, 'safe_steps': loop.safe_steps,
            'losses': loop.losses, 'resumes': loop.resumes,
            'foreign_commands': src.foreign, 'unknown_publisher_commands': src.unknown,
            'foreign_nodes': ', '.join(sorted(src.foreign_nodes)),
            'malformed_commands': self.loop.malformed_commands,
            'nonfinite_commands': self.nonfinite_commands,
            'deadline_missed': w['deadline_missed'], 'alive_publishers': w['alive'],
            'matched_publishers': w['publishers']}

    def _log_safety(self, sample: Sample) -> None:
        loop = self.loop
        if (loop.losses, loop.resumes) == self._reported:
            return
        if loop.losses > self._reported[0]:
            self.get_logger().error(
                f'commands lost for more than {loop.loss_periods} periods: safe command '
                f'({loop.safe}) from step {sample.step - 1}')
        if loop.resumes > self._reported[1]:
            self.get_logger().info(f'commands back: step {sample.step - 1} applies the '
                                   f'regulator\'s command after {loop.safe_steps} safe steps')
        self._reported = (loop.losses, loop.resumes)
        self._publish_watch()

    def destroy_node(self) -> None:
        self.command_sub.destroy()
        super().destroy_node()

    def report(self) -> None:
        t0 = self._t0 if self._t0 is not None else self.get_clock().now()
        wall = max((self.get_clock().now() - t0).nanoseconds * 1e-9, 1e-9)
        self.get_logger().info(
            f'done: {self.loop.step} steps in {wall:.3f} s ({self.loop.step / wall:.1f} steps/s), '
            f'deadline misses {self.loop.deadline_misses}, late ticks {self.loop.late_ticks}, '
            f'stale commands '
            f'{self.loop.stale_commands}, re-sent samples {self.resends}, safe steps '
            f'{self.loop.safe_steps}, rejected commands {self.sources.rejected} foreign + '
            f'{self.sources.unknown} unverified + {self.loop.malformed_commands} malformed')

    def publish(self, sample: Sample) -> None:
        msg = self._msg
        stamp(self, msg.header)
        copy_fields(msg, sample, SAMPLE_FIELDS)
        msg.y = sample.y.tolist()
        msg.u_applied = sample.u_applied.tolist()
        msg.foreign_commands = self.sources.rejected
        msg.unverified_commands = self.sources.unknown
        msg.rejected_commands = self.loop.malformed_commands
        self.output_pub.publish(msg)
        # Ground truth after the output: off the lock-step chain (only the recorder reads it).
        truth = self._truth
        truth.header = msg.header
        truth.step = sample.step
        truth.y_true = sample.y_true.tolist()
        truth.failure_output = sample.failure_output.tolist()
        truth.active_failures = list(sample.active_failures)
        self.truth_pub.publish(truth)
        self._log_safety(sample)
        if sample.step == 0 and self._t0 is None:
            self._t0 = self.get_clock().now()
        if sample.final:
            self.report()
            # Stay until the last samples are acknowledged by their readers, then exit.
            self.create_timer(self.linger, self._finish)

    def _finish(self) -> None:
        self.finished = True


def main(args=None) -> None:
    sys.exit(run_node(PlantNode, args))


if __name__ == '__main__':
    main()
