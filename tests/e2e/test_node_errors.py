"""A node started by hand with a bad parameter says so in one line and exits with code 2."""
import pathlib
import subprocess

import pytest


def plant_exe() -> str:
    from ament_index_python.packages import get_package_prefix
    return str(pathlib.Path(get_package_prefix('fda_plant')) / 'lib' / 'fda_plant' / 'plant')


@pytest.mark.parametrize('args, expected', [
    (['-p', 'expected_subscribers:=500'], 'parameter expected_subscribers:'),
    (['-p', 'expected_subscribers:=abc'], 'parameter expected_subscribers:'),
    (['-p', 'mode:=fast'], 'parameter mode:'),
    ([], 'parameter scenario: required'),
    (['-p', 'scenario:=/nonexistent/s.yaml'], '/nonexistent/s.yaml: cannot read'),
])
def test_bad_parameter_one_line_exit_2(args, expected, tmp_path):
    scenario = tmp_path / 's.yaml'
    scenario.write_text('steps: 10\n')
    if not any(a.startswith('scenario:=') for a in args) and expected.find('scenario') < 0:
        args = args + ['-p', f'scenario:={scenario}']
    proc = subprocess.run([plant_exe(), '--ros-args', *args], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith('error:')]
    assert len(errors) == 1 and expected in errors[0], proc.stderr
    assert 'Traceback' not in proc.stderr


def test_a_missing_dds_profile_is_refused(tmp_path):
    import os
    env = dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(tmp_path / 'missing.xml'))
    proc = subprocess.run([plant_exe(), '--ros-args', '-p', 'scenario:=/x.yaml'], env=env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert 'refusing to start DDS' in proc.stderr
