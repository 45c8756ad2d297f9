"""Test environment: loopback-only DDS and a ROS domain no other run on this machine holds."""
from __future__ import annotations

import fcntl
import os
import pathlib
import random
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
_DOMAIN_LOCK = None


def _claim_domain() -> int:
    global _DOMAIN_LOCK
    folder = pathlib.Path(os.environ.get('TMPDIR', '/tmp')) / 'fda-domains'
    folder.mkdir(parents=True, exist_ok=True)
    ids = list(range(1, 101))
    random.shuffle(ids)
    for domain in ids:
        handle = open(folder / f'{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _DOMAIN_LOCK = handle  # held until the test session ends
        return domain
    raise RuntimeError(f'no free ROS_DOMAIN_ID in 1..100 (locks in {folder})')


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
