"""Rewrite the wheel builder's Python paths in the ROS wheels' exported CMake files.

The ros-jazzy-* wheels export CMake files naming /opt/python/cp311-cp311/include/python3.11 and the
builder's numpy include dir; CMake's generate step then fails with "includes non-existent path".
Usage: python fix_cmake_paths.py VENV
"""
import pathlib
import sys
import sysconfig

import numpy

BUILDER_INCLUDE = '/opt/python/cp311-cp311/include/python3.11'
BUILDER_NUMPY = '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include'


def main(argv: list[str]) -> int:
    venv = pathlib.Path(argv[1])
    here_include = sysconfig.get_paths()['include']
    here_numpy = numpy.get_include()
    changed = 0
    for path in sorted((venv / 'share').glob('*/cmake/*.cmake')):
        text = path.read_text()
        if BUILDER_INCLUDE not in text and BUILDER_NUMPY not in text:
            continue
        text = text.replace(BUILDER_NUMPY, here_numpy).replace(BUILDER_INCLUDE, here_include)
        path.write_text(text)
        changed += 1
    print(f'[setup] {changed} CMake files rewritten')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
