"""ROS_DOMAIN_IDs of this machine's runs: one lock file per domain, held while in use.

The tests take 10..99, the benchmarks 100..199, so that a benchmark never talks to a test
run's graph and two test runs never share a domain (``/tmp/swingup-ros-domain-<d>.lock``,
``flock``ed until the process exits).
"""

from __future__ import annotations

import contextlib
import fcntl
from pathlib import Path
from typing import IO

_held: list[IO[str]] = []  # the locks of this process, held until it exits


def claim(first: int, count: int, start: int, skip_bound: bool = False) -> int:
    """Lock a free domain in ``first .. first + count - 1``, trying ``start`` first.

    ``skip_bound`` also passes over a domain with a UDP port bound in its RTPS range
    (7400 + 250 d + 0..249): a graph started there without taking the lock.
    """
    busy = _bound_udp_ports() if skip_bound else set()
    for offset in range(count):
        domain = first + (start - first + offset) % count
        base = 7400 + 250 * domain
        if any(base <= port < base + 250 for port in busy):
            continue
        handle = open(f"/tmp/swingup-ros-domain-{domain}.lock", "w")  # noqa: SIM115
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _held.append(handle)
        return domain
    raise RuntimeError(f"no free ROS_DOMAIN_ID in {first}..{first + count - 1}")


def _bound_udp_ports() -> set[int]:
    ports: set[int] = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        with contextlib.suppress(OSError):
            for line in Path(table).read_text().splitlines()[1:]:
                with contextlib.suppress(IndexError, ValueError):
                    ports.add(int(line.split()[1].rsplit(":", 1)[1], 16))
    return ports
