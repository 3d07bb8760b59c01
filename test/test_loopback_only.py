"""No process the project starts sends DDS traffic off loopback.

Measured, not assumed: a raw packet socket (AF_PACKET, needs root, as CI runs) watches
every interface while two node processes discover each other and exchange messages. RTPS
packets (every DDS packet starts with the magic ``RTPS``) must appear on ``lo`` (so the
sniffer demonstrably works) and on no other interface.
"""

from __future__ import annotations

import os
import socket
import struct
import sys
import threading
import time
from collections import Counter

import pytest
from conftest import ROOT, ros_env

PEER = [sys.executable, str(ROOT / "test" / "peers" / "interface_peer.py")]
ETH_P_ALL = 0x0003


def _is_rtps(frame: bytes) -> bool:
    """True if the frame is an IPv4/IPv6 UDP datagram whose payload starts with RTPS."""
    if len(frame) < 62:
        return False
    offset = 14  # Ethernet header (all zeros on lo, but present)
    ethertype = struct.unpack("!H", frame[12:14])[0]
    if ethertype == 0x0800:
        ihl = (frame[offset] & 0x0F) * 4
        if frame[offset + 9] != 17:
            return False
        payload = offset + ihl + 8
    elif ethertype == 0x86DD:
        if frame[offset + 6] != 17:
            return False
        payload = offset + 40 + 8
    else:
        return False
    return frame[payload:payload + 4] == b"RTPS"


def _sniff(stop: threading.Event, counts: Counter) -> None:
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
    sock.settimeout(0.2)
    try:
        while not stop.is_set():
            try:
                frame, addr = sock.recvfrom(65535)
            except TimeoutError:
                continue
            if _is_rtps(frame):
                counts[addr[0]] += 1
    finally:
        sock.close()


@pytest.mark.ros
@pytest.mark.skipif(os.geteuid() != 0, reason="a raw packet socket needs root (CI runs as root)")
def test_dds_traffic_stays_on_loopback(nodes) -> None:
    counts: Counter = Counter()
    stop = threading.Event()
    sniffer = threading.Thread(target=_sniff, args=(stop, counts), daemon=True)
    sniffer.start()
    time.sleep(0.3)
    env = ros_env()
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    # The project's environment entry point sets this; the test checks its effect.
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    peer_a = nodes(PEER, "peer_a", env)
    client = nodes([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                    str(ROOT / "test" / "test_interfaces.py"), "-k", "crosses"],
                   "client", env)
    client.proc.wait(120)
    time.sleep(0.5)
    stop.set()
    sniffer.join(2)
    assert client.proc.returncode == 0, client.log()
    assert peer_a.alive()
    assert counts["lo"] > 0, f"the sniffer saw no RTPS on lo at all: {dict(counts)}"
    off_loopback = {k: v for k, v in counts.items() if k != "lo"}
    assert not off_loopback, f"RTPS packets left loopback: {off_loopback}"
