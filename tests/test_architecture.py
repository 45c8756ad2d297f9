"""Guards of the layout, read from the sources (import statements, function-level ones
included), never by importing them:

- the pure core (fda_core, the algorithms of the plant, diagnosis and regulator packages, and
  the offline lock-step run) imports no rclpy, directly or through any project module it
  reaches, so the same core runs offline, in tune and in the nodes bit for bit;
- the packages import each other only downwards (fda_core, fda_ros below fda_plant, below
  fda_diagnosis and fda_regulator, which never import each other, below fda_bringup, below
  fda_experiments);
- each package.xml declares exactly the packages its modules import."""
import ast
import pathlib
import sys
from xml.etree import ElementTree

import pytest
from fda_experiments.reproduction_inputs import source_files

ROOT = pathlib.Path(__file__).resolve().parents[1]
SRC = ROOT / 'ros_ws' / 'src'
# every module of these packages but their nodes is core (the ROS layer is fda_ros)
CORE_PACKAGES = ('fda_core', 'fda_plant', 'fda_diagnosis', 'fda_regulator')
OFFLINE_RUN = ('fda_bringup.simulate',)
PACKAGES = tuple(sorted(p.name for p in SRC.glob('fda_*') if (p / 'setup.py').is_file()))
# the project packages each may import (fda_msgs: the message definitions, no rclpy)
MAY_IMPORT = {
    'fda_core': {'fda_msgs'},
    'fda_ros': {'fda_msgs', 'fda_core'},
    'fda_plant': {'fda_msgs', 'fda_core', 'fda_ros'},
    'fda_diagnosis': {'fda_msgs', 'fda_core', 'fda_ros', 'fda_plant'},
    'fda_regulator': {'fda_msgs', 'fda_core', 'fda_ros', 'fda_plant'},
    'fda_bringup': {'fda_msgs', 'fda_core', 'fda_ros', 'fda_plant', 'fda_diagnosis',
                    'fda_regulator'},
    'fda_experiments': {'fda_msgs', 'fda_core', 'fda_ros', 'fda_plant', 'fda_diagnosis',
                        'fda_regulator', 'fda_bringup'},
}


def core_modules() -> list[str]:
    names = []
    for package in CORE_PACKAGES:
        for path in sorted((SRC / package / package).glob('*.py')):
            if path.stem.endswith('_node'):
                continue
            names.append(package if path.stem == '__init__' else f'{package}.{path.stem}')
    return names + list(OFFLINE_RUN)


def imports_rclpy(path: pathlib.Path) -> bool:
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            if any(alias.name.split('.')[0] == 'rclpy' for alias in node.names):
                return True
        elif isinstance(node, ast.ImportFrom) and not node.level:
            if (node.module or '').split('.')[0] == 'rclpy':
                return True
    return False


def test_the_guard_sees_an_rclpy_import(tmp_path):
    """The check itself can fail: a module with a function-level rclpy import is caught."""
    bad = tmp_path / 'bad.py'
    bad.write_text('def f():\n    from rclpy.node import Node\n    return Node\n')
    good = tmp_path / 'good.py'
    good.write_text('import numpy as np\nfrom .rclpy_like import x\n')
    assert imports_rclpy(bad) and not imports_rclpy(good)


@pytest.mark.parametrize('module', core_modules())
def test_a_core_module_reaches_no_rclpy(module):
    reached = [p for p in source_files(ROOT, module) if imports_rclpy(p)]
    assert not reached, (f'{module} reaches rclpy through '
                         f'{", ".join(str(p.relative_to(ROOT)) for p in reached)}')


# import name -> the rosdep key package.xml declares it by (ROS packages go by their own name)
ROSDEP_KEYS = {'numpy': 'python3-numpy', 'yaml': 'python3-yaml', 'scipy': 'python3-scipy',
               'torch': 'python3-torch', 'matplotlib': 'python3-matplotlib',
               'PIL': 'python3-pil', 'mcap': 'python3-mcap', 'mcap_ros2': 'python3-mcap-ros2',
               'rosbags': 'python3-rosbags', 'tqdm': 'python3-tqdm', 'dask': 'python3-dask',
               'distributed': 'python3-distributed'}


def imported_distributions(package: str) -> set[str]:
    """Top-level names every module of ``package`` imports (absolute imports, function-level
    ones included), less the standard library and the package itself."""
    names = set()
    for path in (SRC / package / package).glob('*.py'):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                names.add(node.module.split('.')[0])
    return {ROSDEP_KEYS.get(n, n) for n in names
            if n not in sys.stdlib_module_names and n != package}


def declared(package: str) -> set[str]:
    root = ElementTree.parse(SRC / package / 'package.xml').getroot()
    return {e.text.strip() for tag in ('depend', 'exec_depend') for e in root.iter(tag)}


@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_declares_exactly_what_the_package_imports(package):
    used, listed = imported_distributions(package), declared(package)
    assert used == listed, (f'{package}/package.xml: imported but not declared '
                            f'{sorted(used - listed)}, declared but not imported '
                            f'{sorted(listed - used)}')


def test_every_package_has_its_place_in_the_layering():
    assert set(PACKAGES) == set(MAY_IMPORT)


@pytest.mark.parametrize('package', PACKAGES)
def test_a_package_imports_only_the_packages_below_it(package):
    project = {n for n in imported_distributions(package) if n.startswith('fda_')}
    assert project <= MAY_IMPORT[package], (
        f'{package} imports {sorted(project - MAY_IMPORT[package])}, above or beside it')


def test_diagnosis_and_regulator_never_import_each_other():
    assert 'fda_regulator' not in imported_distributions('fda_diagnosis')
    assert 'fda_diagnosis' not in imported_distributions('fda_regulator')
