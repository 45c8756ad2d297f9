"""The FDA node graph of a run: its nodes, their ROS parameters, and how to start them."""
from __future__ import annotations

import os
import pathlib
import shutil
from dataclasses import dataclass

import yaml


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: ROS package, executable, node name."""

    package: str
    executable: str
    name: str


NODES = (
    NodeSpec('fda_bringup', 'recorder', 'recorder'),
    NodeSpec('fda_diagnosis', 'detector', 'detector'),
    NodeSpec('fda_diagnosis', 'diagnosis', 'diagnosis'),
    NodeSpec('fda_regulator', 'regulator', 'regulator'),
    NodeSpec('fda_plant', 'plant', 'plant'),
)


def graph_nodes(*, diagnosis: bool) -> tuple:
    """The nodes of a run: the diagnosis node only with the multiple-model FDA (chapter VI)."""
    return tuple(n for n in NODES if diagnosis or n.name != 'diagnosis')


def node_params(*, scenario_file: str, bag: str | None, steps: int, mode: str,
                diagnosis: bool = False) -> dict:
    """ROS params YAML content (``--ros-args --params-file``) for every node of a run."""
    from fda_plant.topics import DIAGNOSIS_STATUS, TYPES
    # detector, regulator (+ diagnosis) (+ recorder) listen to plant/output
    plant_subscribers = 2 + (1 if diagnosis else 0) + (1 if bag else 0)
    params = {
        'plant': {'ros__parameters': {'scenario': scenario_file, 'mode': mode,
                                      'expected_subscribers': plant_subscribers}},
        'detector': {'ros__parameters': {'scenario': scenario_file}},
        'regulator': {'ros__parameters': {'scenario': scenario_file}},
    }
    if diagnosis:
        params['diagnosis'] = {'ros__parameters': {'scenario': scenario_file}}
    if bag:
        topics = [t for t in TYPES if diagnosis or t != DIAGNOSIS_STATUS]
        params['recorder'] = {'ros__parameters': {'bag': bag, 'steps': steps, 'topics': topics,
                                                  'scenario': scenario_file}}
    return params


def write_params(path: pathlib.Path, params: dict) -> None:
    path.write_text(yaml.safe_dump(params, sort_keys=False))


def node_command(spec: NodeSpec, params_file: str) -> list[str]:
    """How a ROS user starts the node: ``ros2 run`` where it exists, else the installed exe."""
    ros_args = ['--ros-args', '--params-file', params_file]
    if shutil.which('ros2') and os.environ.get('FDA_NO_ROS2_RUN') != '1':
        return ['ros2', 'run', spec.package, spec.executable] + ros_args
    from ament_index_python.packages import get_package_prefix
    exe = pathlib.Path(get_package_prefix(spec.package)) / 'lib' / spec.package / spec.executable
    return [str(exe)] + ros_args
