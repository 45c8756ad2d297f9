"""Spinning an executor in the node tests until a condition holds
(tests/fda_plant/test_bridge.py, tests/fda_plant/test_bridge_node.py)."""
import time


def spin_executor_until(executor, done, timeout, what):
    """Spin until ``done()``; fail naming ``what`` after ``timeout`` s (a generous bound: the
    machine is shared, nothing is timed)."""
    start = time.monotonic()
    while not done():
        executor.spin_once(timeout_sec=0.02)
        assert time.monotonic() - start < timeout, what
