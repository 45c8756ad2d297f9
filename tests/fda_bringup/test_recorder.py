"""The recorder process finalizes its bag on SIGTERM and on SIGINT."""
import pathlib
import signal
import subprocess
import time

import pytest

pytest.importorskip('rclpy')


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_recorder_finalizes_on_signal(tmp_path, sig):
    from ament_index_python.packages import get_package_prefix
    from fda_bringup.bag import read_bag
    exe = pathlib.Path(get_package_prefix('fda_bringup')) / 'lib' / 'fda_bringup' / 'recorder'
    bag = tmp_path / 'bag'
    proc = subprocess.Popen([str(exe), '--ros-args', '-p', f'bag:={bag}'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while not list(bag.glob('*.mcap')) and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(0.5)
        proc.send_signal(sig)
        out = proc.communicate(timeout=30)[0].decode()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    assert (bag / 'metadata.yaml').is_file()
    from fda_ros.topics import TYPES
    assert set(read_bag(bag)) == set(TYPES)


def test_recorder_refuses_an_existing_bag(tmp_path):
    from ament_index_python.packages import get_package_prefix
    exe = pathlib.Path(get_package_prefix('fda_bringup')) / 'lib' / 'fda_bringup' / 'recorder'
    (tmp_path / 'bag').mkdir()
    proc = subprocess.run([str(exe), '--ros-args', '-p', f'bag:={tmp_path / "bag"}'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert 'parameter bag: cannot write' in proc.stderr and 'Traceback' not in proc.stderr
