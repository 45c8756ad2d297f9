"""A ROS_DOMAIN_ID no other run on this machine holds (the Python twin of fda_claim_domain in
scripts/lib.sh): an flock on ${TMPDIR:-/tmp}/fda-domains/<id>.lock, held while the returned
handle stays open."""
from __future__ import annotations

import fcntl
import os
import pathlib
import random


def claim_ros_domain():
    """Lock a free domain id in 1..100; returns (domain, handle). Keep the handle open for as
    long as the domain is in use (closing it releases the claim)."""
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
        return domain, handle
    raise RuntimeError(f'no free ROS_DOMAIN_ID in 1..100 (locks in {folder})')
