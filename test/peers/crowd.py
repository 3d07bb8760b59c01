"""N clients asking the supervisor for a regrasp at the same moment; prints their answers
as one JSON list. Run as a process: ``python test/peers/crowd.py N``."""

from __future__ import annotations

import json
import sys
import time

import rclpy

from swingup_interfaces.srv import Regrasp
from swingup_supervisor.regrasp_client import as_dict, build_request


def main() -> int:
    count = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    rclpy.init()
    node = rclpy.create_node("crowd")
    clients = [node.create_client(Regrasp, "/swingup/regrasp") for _ in range(count)]
    if not all(c.wait_for_service(timeout_sec=30) for c in clients):
        print(json.dumps({"error": "no supervisor"}))
        return 2
    # wait_for_service sees the request path only; the server must also discover each
    # client's reply reader, or its answer is dropped (a Fast DDS service-discovery race
    # that grows with load and with the number of new clients): give discovery time.
    end = time.monotonic() + 5.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    futures = [c.call_async(build_request(80.0, -110.0, 130.0)) for c in clients]
    end = time.monotonic() + 120
    while time.monotonic() < end and not all(f.done() for f in futures):
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps([as_dict(f.result()) if f.done() else None for f in futures]))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
