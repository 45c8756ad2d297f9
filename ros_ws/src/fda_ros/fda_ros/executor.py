"""A lean single-threaded executor for the lock-step loop.

rclpy's SingleThreadedExecutor rebuilds its wait set, wraps every callback in a Task and walks
every node's entities on each ``spin_once``: about 200 us per callback here, more than a
lock-step step's work, and the graph's speed is bounded by it. This executor keeps one wait set,
rebuilds it only when a node says its entities changed (rclpy nodes call ``executor.wake()`` on
every create/destroy), and calls plain (non-async) callbacks of subscriptions, timers and
services directly.

It uses rclpy's own wait-set binding (``_rclpy.WaitSet``), as the stock executors do; it is
tested against the pinned rclpy (Jazzy 7.1). ``make_executor()`` falls back to the stock
SingleThreadedExecutor when that binding is missing or ``FDA_EXECUTOR=stock``.
"""
from __future__ import annotations

import os
import time

from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerGuardCondition
from rclpy.subscription import Subscription
from rclpy.waitable import NumberOfEntities
from rclpy.utilities import get_default_context, timeout_sec_to_nsec


class LeanExecutor:
    """Spin a few nodes with synchronous callbacks; the subset of the Executor API the FDA uses."""

    def __init__(self, *, context=None, batch_period: float = 0.0) -> None:
        # batch_period > 0: after each wake-up, drain every queued message and then sleep that
        # long, so a consumer off the critical path (the recorder) wakes once per batch instead
        # of once per message and leaves the CPUs to the lock-step chain.
        self._batch_period = batch_period
        self._context = context or get_default_context()
        self._nodes: list = []
        self._sigint_gc = SignalHandlerGuardCondition(self._context)
        self._wake_gc = GuardCondition(None, None, context=self._context)
        self._dirty = True
        self._wait_set = None
        self._subs: dict = {}
        self._timers: dict = {}
        self._services: dict = {}
        self._guards: list = []
        self._waitables: list = []

    def add_node(self, node) -> bool:
        if node in self._nodes:
            return False
        self._nodes.append(node)
        node.executor = self  # so that the node calls wake() when its entities change
        self._dirty = True
        return True

    def remove_node(self, node) -> None:
        if node in self._nodes:
            self._nodes.remove(node)
            node.executor = None
            self._dirty = True

    def wake(self) -> None:
        """A node's entities changed: rebuild the wait set before the next wait."""
        self._dirty = True
        if self._wake_gc is not None:
            self._wake_gc.trigger()

    def get_nodes(self) -> list:
        return list(self._nodes)

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        """Release the nodes and every handle of this executor: the wait set and the entity
        tables first (they refer to the nodes' entities), then the guard conditions."""
        for node in list(self._nodes):
            self.remove_node(node)
        self._wait_set = None
        self._subs, self._timers, self._services = {}, {}, {}
        self._guards, self._waitables = [], []
        for name in ('_sigint_gc', '_wake_gc'):
            guard = getattr(self, name)
            if guard is not None:
                guard.destroy()
                setattr(self, name, None)
        return True

    def _rebuild_if_needed(self) -> None:
        if not self._dirty:
            return
        self._dirty = False
        for node in self._nodes:
            if any(True for _ in node.clients):
                raise RuntimeError(f'LeanExecutor: node {node.get_name()} has service clients, '
                                   'which it does not serve; use FDA_EXECUTOR=stock')
        subs = [s for n in self._nodes for s in n.subscriptions]
        timers = [t for n in self._nodes for t in n.timers]
        services = [s for n in self._nodes for s in n.services]
        guards = [g for n in self._nodes for g in n.guards] + [self._sigint_gc, self._wake_gc]
        # Waitables (e.g. the QoS-event handlers of /rosout) bring their own entities.
        waitables = [w for n in self._nodes for w in n.waitables]
        counts = NumberOfEntities(len(subs), len(guards), len(timers), 0, len(services))
        for waitable in waitables:
            counts += waitable.get_num_entities()
        self._waitables = waitables
        self._subs = {s.handle.pointer: s for s in subs}
        self._timers = {t.handle.pointer: t for t in timers}
        self._services = {s.handle.pointer: s for s in services}
        self._guards = guards
        self._wait_set = _rclpy.WaitSet(
            counts.num_subscriptions, counts.num_guard_conditions, counts.num_timers,
            counts.num_clients, counts.num_services, counts.num_events, self._context.handle)

    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Wait up to ``timeout_sec`` and run every callback that became ready."""
        self._rebuild_if_needed()
        ws = self._wait_set
        ws.clear_entities()
        for sub in self._subs.values():
            ws.add_subscription(sub.handle)
        for tmr in self._timers.values():
            ws.add_timer(tmr.handle)
        for srv in self._services.values():
            ws.add_service(srv.handle)
        for gc in self._guards:
            ws.add_guard_condition(gc.handle)
        for waitable in self._waitables:
            waitable.add_to_wait_set(ws)
        with self._context.handle:
            ws.wait(timeout_sec_to_nsec(timeout_sec))
        if not self._context.ok():
            raise ExternalShutdownException()
        # Messages before timers: a command that is in when the plant's tick fires counts.
        for pointer in ws.get_ready_entities('subscription'):
            sub = self._subs.get(pointer)
            if sub is None:
                continue
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
                with_info = sub._callback_type is Subscription.CallbackType.WithMessageInfo
                while taken is not None:
                    if with_info:
                        sub.callback(*taken)   # (msg, msg_info), as rclpy's executors do
                    else:
                        sub.callback(taken[0])
                    taken = (sub.handle.take_message(sub.msg_type, sub.raw)
                             if self._batch_period else None)
        for pointer in ws.get_ready_entities('timer'):
            tmr = self._timers.get(pointer)
            if tmr is not None:
                with tmr.handle:
                    tmr.handle.call_timer()
                tmr.callback()
        for waitable in self._waitables:
            if waitable.is_ready(ws):
                _run_to_completion(waitable.execute(waitable.take_data()))
        for pointer in ws.get_ready_entities('service'):
            srv = self._services.get(pointer)
            if srv is None:
                continue
            with srv.handle:
                request, header = srv.handle.service_take_request(srv.srv_type.Request)
            if header is not None:
                srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
        if self._batch_period:
            time.sleep(self._batch_period)


def _run_to_completion(coroutine) -> None:
    # Waitables' execute() is a coroutine that awaits nothing for the handlers used here.
    try:
        coroutine.send(None)
    except StopIteration:
        return
    coroutine.close()
    raise RuntimeError('LeanExecutor: a waitable awaited; use FDA_EXECUTOR=stock')


def make_executor(*, context=None, batch_period: float = 0.0):
    """The lean executor, or rclpy's SingleThreadedExecutor if FDA_EXECUTOR=stock."""
    if os.environ.get('FDA_EXECUTOR', 'lean') == 'stock' or not hasattr(_rclpy, 'WaitSet'):
        return SingleThreadedExecutor(context=context)
    return LeanExecutor(context=context, batch_period=batch_period)
