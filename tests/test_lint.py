"""One combined linter test: flake8 with the ament conventions (99 columns, single quotes
are a convention only) over every Python package, the tests and the scripts."""
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_flake8():
    targets = [str(p) for p in sorted((ROOT / 'ros_ws' / 'src').glob('fda_*'))
               if (p / 'setup.py').exists()]
    targets += [str(ROOT / 'tests'), str(ROOT / 'scripts')]
    proc = subprocess.run([sys.executable, '-m', 'flake8', '--max-line-length=99',
                           '--extend-exclude=build,install,log', *targets],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
