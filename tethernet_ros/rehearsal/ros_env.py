"""The ROS environment variables the tools read, checked: errors name the variable."""
from __future__ import annotations

import fcntl
import tempfile
from collections.abc import Mapping
from pathlib import Path

from tethernet_ros.errors import InputError

DOMAIN_ID_MAX = 232  # Fast DDS: a higher domain gives port numbers above 65535
DISCOVERY_RANGES = ('SUBNET', 'LOCALHOST', 'OFF', 'SYSTEM_DEFAULT')
_claimed: list = []  # the lock files of the domains this process claimed (held until it exits)


def domain_id(env: Mapping[str, str]) -> int | None:
    """ROS_DOMAIN_ID as an integer, None when unset or empty (the ROS default applies)."""
    raw = env.get('ROS_DOMAIN_ID', '')
    if not raw.strip():
        return None
    try:
        value = int(raw)
    except ValueError:
        value = -1
    if not 0 <= value <= DOMAIN_ID_MAX:
        raise InputError(f'ROS_DOMAIN_ID = {raw!r}: must be an integer in [0, {DOMAIN_ID_MAX}]')
    return value


def check(env: Mapping[str, str]) -> None:
    """Refuse a ROS_DOMAIN_ID or ROS_AUTOMATIC_DISCOVERY_RANGE that ROS would not take."""
    domain_id(env)
    raw = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '')
    if raw and raw not in DISCOVERY_RANGES:
        raise InputError(f'ROS_AUTOMATIC_DISCOVERY_RANGE = {raw!r}: must be one of '
                         f'{", ".join(DISCOVERY_RANGES)}')


def claim_domain_id(start: int) -> int:
    """A ROS_DOMAIN_ID in [1, DOMAIN_ID_MAX] that no other process on this machine has claimed,
    nor this one before: the first from `start` on (modulo the range) whose lock file in the
    temporary directory this process can lock. The claim lasts as long as the process, so
    parallel test runs, benchmarks and missions never share a domain."""
    for k in range(DOMAIN_ID_MAX):
        domain = 1 + (start + k) % DOMAIN_ID_MAX
        lock = open(Path(tempfile.gettempdir()) / f'tethernet_ros_domain_{domain}.lock', 'a')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        _claimed.append(lock)
        return domain
    raise InputError(f'every ROS_DOMAIN_ID from 1 to {DOMAIN_ID_MAX} is claimed by a process on '
                     'this machine: set ROS_DOMAIN_ID, or stop some of them')


def release_domain_id(domain: int) -> None:
    """Give up this process's claim on `domain` (the nodes that used it have stopped), so a
    long-lived process (a test suite) holds only the domains in use."""
    for lock in _claimed:
        if Path(lock.name).name == f'tethernet_ros_domain_{domain}.lock':
            _claimed.remove(lock)
            lock.close()
            return
