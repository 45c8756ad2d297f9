"""A node whose cleanup hangs does not outlive it: run_node's SIGALRM ends the process."""
import signal
import subprocess
import sys
import textwrap

HANGING_NODE = textwrap.dedent('''
    import sys
    from rclpy.node import Node
    from fda_ros.node_main import run_node

    class HangsInClose(Node):
        def __init__(self):
            super().__init__('hangs_in_close')
            self.finished = True     # leave the spin at once, straight into the cleanup

        def close(self):
            while True:              # a teardown that never returns, busy
                pass

    sys.exit(run_node(HangsInClose, sys.argv, cleanup_timeout=1))
''')


# a node that is done at once: run_node goes straight to the cleanup
DONE_NODE = textwrap.dedent('''
    import signal, sys, time
    from rclpy.node import Node
    from fda_ros.node_main import run_node

    class Done(Node):
        def __init__(self):
            super().__init__('done_at_once')
            self.finished = True
''')


def _run(tmp_path, source: str) -> subprocess.CompletedProcess:
    script = tmp_path / 'node.py'
    script.write_text(source)
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=60)


def test_a_hanging_cleanup_is_ended_by_the_kernel(tmp_path, fault_ledger):
    proc = _run(tmp_path, HANGING_NODE)
    ended = proc.returncode == -signal.SIGALRM
    fault_ledger.record('node cleanup hangs (busy loop in close)', survived=ended,
                        detail=f'exit {proc.returncode}')
    assert ended, (proc.returncode, proc.stderr[-500:])


def test_a_normal_cleanup_leaves_no_alarm_behind(tmp_path):
    proc = _run(tmp_path, DONE_NODE + textwrap.dedent('''
        code = run_node(Done, sys.argv, cleanup_timeout=1)
        time.sleep(2)                # an alarm still armed would kill the process here
        default = signal.getsignal(signal.SIGALRM) == signal.SIG_DFL
        print('alarm', signal.alarm(0), 'default', default)
        sys.exit(code)
    '''))
    assert proc.returncode == 0, proc.stderr[-500:]
    assert 'alarm 0 default True' in proc.stdout, proc.stdout


def test_a_node_main_keeps_the_alarm_through_the_interpreter_exit(tmp_path):
    """args None (a node's own main): a hang after run_node returns, where the interpreter
    tears DDS down, is ended too."""
    proc = _run(tmp_path, DONE_NODE + textwrap.dedent('''
        run_node(Done, cleanup_timeout=1)
        while True:                  # stands for a hang in the exit's teardown
            time.sleep(0.1)
    '''))
    assert proc.returncode == -signal.SIGALRM, (proc.returncode, proc.stderr[-500:])
