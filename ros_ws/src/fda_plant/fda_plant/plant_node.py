"""Plant node: publishes y(k) and applies the regulator's u(k), lock-step or in real time."""
from __future__ import annotations

import sys
import time

from fda_msgs.msg import ControlCommand, PlantOutput, PlantTruth
from rclpy.node import Node

from .build import make_plant
from .loop import PlantLoop, Sample
from .ros_common import (SCENARIO, Param, declare, health_reporter, node_scenario, publisher,
                         run_node, stamp, subscription)
from .scenario import MODES
from .topics import COMMAND, PLANT_OUTPUT, PLANT_TRUTH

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
)


class PlantNode(Node):
    """Thin wrapper of :class:`fda_plant.loop.PlantLoop`."""

    def __init__(self) -> None:
        super().__init__('plant', start_parameter_services=False)
        p = declare(self, PARAMS)
        scenario = node_scenario(p)
        mode = p['mode'] or scenario.mode
        self.period = p['period'] or scenario.period
        self.loop = PlantLoop(make_plant(scenario), steps=scenario.steps,
                              realtime=mode == 'realtime', period=self.period)
        self.dt = scenario.dt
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
        self.command_sub = subscription(self, ControlCommand, COMMAND, self.on_command)
        self._started = False
        self._last_progress = None
        self._poll = self.create_timer(0.01, self.on_poll)
        health_reporter(self, self._health)
        self._tick = None
        self._t0 = None
        self.get_logger().info(f'scenario {scenario.name}: {scenario.steps} steps, {mode}'
                               + (f' at {1.0 / self.period:g} Hz' if mode == 'realtime' else ''))

    def _health(self) -> tuple:
        from diagnostic_msgs.msg import DiagnosticStatus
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
            # A lost sample would stall the lock-step chain; consumers ignore duplicates.
            self.resends += 1
            self._last_progress = now
            self.publish(self.loop.last_sample)

    def on_command(self, msg: ControlCommand) -> None:
        if not self._started:
            # no y(0) is out yet, so no regulator has answered one: not a command of this run
            self.loop.stale_commands += 1
            return
        sample = self.loop.on_command(msg.step, msg.u)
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

    def report(self) -> None:
        t0 = self._t0 if self._t0 is not None else self.get_clock().now()
        wall = max((self.get_clock().now() - t0).nanoseconds * 1e-9, 1e-9)
        self.get_logger().info(
            f'done: {self.loop.step} steps in {wall:.3f} s ({self.loop.step / wall:.1f} steps/s), '
            f'deadline misses {self.loop.deadline_misses}, late ticks {self.loop.late_ticks}, '
            f'stale commands '
            f'{self.loop.stale_commands}, re-sent samples {self.resends}')

    def publish(self, sample: Sample) -> None:
        msg = self._msg
        stamp(self, msg.header)
        msg.step = sample.step
        msg.y = sample.y.tolist()
        msg.u_applied = sample.u_applied.tolist()
        msg.command_step = sample.command_step
        msg.deadline_misses = sample.deadline_misses
        msg.late_ticks = sample.late_ticks
        msg.final = sample.final
        self.output_pub.publish(msg)
        # Ground truth after the output: off the lock-step chain (only the recorder reads it).
        truth = self._truth
        truth.header = msg.header
        truth.step = sample.step
        truth.y_true = sample.y_true.tolist()
        truth.failure_output = sample.failure_output.tolist()
        truth.active_failures = list(sample.active_failures)
        self.truth_pub.publish(truth)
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
