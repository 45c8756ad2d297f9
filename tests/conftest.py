"""Test environment: loopback-only DDS and a ROS domain no other run on this machine holds."""
from __future__ import annotations

import os
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
_DOMAIN_LOCK = None


def _claim_domain() -> int:
    global _DOMAIN_LOCK
    from fda_ros.domain import claim_ros_domain
    domain, _DOMAIN_LOCK = claim_ros_domain()  # held until the test session ends
    return domain


def pytest_configure(config) -> None:
    # Never let a test start DDS on the default (all-interfaces) transports.
    profile = os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '')
    if not profile or not pathlib.Path(profile).is_file():
        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(
            ROOT / 'config' / 'fastdds_loopback.xml')
    # LOCALHOST discovery range makes rmw_fastrtps open sockets on the external interface.
    for name in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOCALHOST_ONLY'):
        os.environ.pop(name, None)
    # A session-wide domain of its own (scripts/test.sh also claims one; FDA_DOMAIN_ID forces).
    if not os.environ.get('ROS_DOMAIN_ID'):
        os.environ['ROS_DOMAIN_ID'] = str(_claim_domain())
    os.environ.setdefault('FDA_ROOT', str(ROOT))


@pytest.fixture
def repo_root() -> pathlib.Path:
    return ROOT


@pytest.fixture
def python() -> str:
    return sys.executable
