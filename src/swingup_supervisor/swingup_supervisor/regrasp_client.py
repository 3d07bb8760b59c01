"""``regrasp``: ask a running graph's supervisor for one regrasp and print the result.

    scripts/regrasp --from 80 --to -110 --pitch 130 [--json]

Degrees at this edge, radians on the wire. Exit code 0 only when the regrasp succeeded,
1 when it was refused or failed, 2 for bad arguments or no supervisor. The JSON carries the
typed outcome (``outcome``, ``reason``: RegraspOutcome's names) beside the sentence.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.node import Node

from swingup_controller.outcome import Outcome, Reason
from swingup_interfaces.srv import Regrasp
from swingup_supervisor.service_call import CallError, Failure

SERVICE = "/swingup/regrasp"


def build_request(theta_from_deg: float, theta_to_deg: float, pitch_deg: float | None,
                  gain: float = 0.0, impact: float = 0.0, tolerance: float = 0.0,
                  timeout: float = 0.0) -> Regrasp.Request:
    """A service request from user-edge degrees; ``pitch_deg=None`` = choose automatically."""
    return Regrasp.Request(
        theta_initial=math.radians(theta_from_deg), theta_goal=math.radians(theta_to_deg),
        pitch=math.nan if pitch_deg is None else math.radians(pitch_deg),
        gain=gain, impact=impact, tolerance=tolerance, timeout=timeout)


#: A new client's reply reader must be discovered by the server before its first answer:
#: Fast DDS drops a response to a reader it has not matched yet ("failed to send response
#: (timeout)"), and wait_for_service sees only the request path. So each node keeps one
#: client and lets discovery settle this long before the client's first request.
REPLY_DISCOVERY_S = 1.0
_clients: dict[int, object] = {}


def _client(node: Node):
    client = _clients.get(id(node))
    if client is None or client not in list(node.clients):  # a new (or another) node
        client = node.create_client(Regrasp, SERVICE)
        _clients[id(node)] = client
        client.fresh = True
    return client


#: How often a caller waiting for a starting supervisor says it is still waiting, s.
WAIT_PROGRESS_S = 10.0


def call(node: Node, request: Regrasp.Request, wait_service_s: float = 30.0,
         wait_result_s: float = 300.0, starting: Callable[[], bool] | None = None,
         ) -> Regrasp.Response:
    """Call the supervisor, spinning ``node``; the response, or :class:`CallError`.

    ``starting``: for a caller that started the supervisor itself (``scripts/demo``), true
    while its process is alive. The wait for the service then lasts as long as that (up to
    ``wait_result_s``), with a line on stderr every :data:`WAIT_PROGRESS_S`: on a loaded
    machine the supervisor's imports alone took more than 30 s, and the demo gave up on a
    supervisor that was about to answer.
    """
    client = _client(node)
    if not _wait_for_service(client, wait_service_s, wait_result_s, starting):
        raise CallError(Failure.UNAVAILABLE, f"no supervisor: {SERVICE} did not appear "
                        f"within {wait_service_s:g} s")
    if client.fresh:
        client.fresh = False
        settle = time.monotonic() + REPLY_DISCOVERY_S
        while time.monotonic() < settle:
            rclpy.spin_once(node, timeout_sec=0.05)
    future = client.call_async(request)
    deadline = time.monotonic() + wait_result_s
    while not future.done() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    if not future.done():
        client.remove_pending_request(future)
        raise CallError(Failure.NO_ANSWER, f"the supervisor did not answer within "
                        f"{wait_result_s:g} s")
    return future.result()


def _wait_for_service(client: Any, wait_s: float, cap_s: float,
                      starting: Callable[[], bool] | None) -> bool:
    if client.wait_for_service(timeout_sec=wait_s):
        return True
    t0, waited = time.monotonic(), wait_s
    while starting is not None and starting() and waited < cap_s:
        print(f"regrasp: still waiting for the supervisor ({waited:.0f} s; it is running)",
              file=sys.stderr, flush=True)
        if client.wait_for_service(timeout_sec=WAIT_PROGRESS_S):
            return True
        waited = wait_s + time.monotonic() - t0
    return False


def as_dict(response: Regrasp.Response) -> dict[str, Any]:
    """The result at the user edge: degrees, and the keys ``scripts/demo --json`` promises."""

    def finite(value: float) -> float | None:
        return value if math.isfinite(value) else None

    def deg(value: float) -> float | None:
        return finite(math.degrees(value))

    return {
        "success": bool(response.success),
        "message": response.message,
        "theta_final_deg": deg(response.theta_final),
        "theta_dot_final": finite(response.theta_dot_final),
        "catch_time_s": finite(response.catch_time),
        "pitch_deg": deg(response.pitch_used),
        "bag": response.bag_path or None,
        "final_phase": response.final_phase,
        "energy_error_final_J": finite(response.energy_error_final),
        "peak_pivot_acceleration": finite(response.peak_pivot_acceleration),
        "linear_slip_count": int(response.linear_slip_count),
        "outcome": Outcome(response.outcome.outcome).name,
        "reason": Reason(response.outcome.reason).name,
        "recorded": bool(response.recorded),
        # The arm against its URDF limits over the episode (None when no episode ran).
        "peak_joint_speed_ratio": finite(response.peak_joint_speed_ratio),
        "peak_joint_effort_ratio": finite(response.peak_joint_effort_ratio),
        "limiting_joint": response.limiting_joint or None,
        # The bar the controller identified before the regrasp (None: it planned with
        # bar.yaml): each value with its 1-sigma, SI units; the start angle in degrees.
        "identified": identified_dict(response.identified),
    }


#: msg/IdentifiedBar's numbers, as the ``identified`` block of the JSON.
IDENTIFIED_KEYS = ("mass", "mass_sigma", "inertia", "inertia_sigma", "com_offset",
                   "com_offset_sigma", "nu", "nu_sigma", "probe_time_s", "probe_travel_m")


def identified_dict(msg: Any) -> dict[str, float | None] | None:
    """msg/IdentifiedBar at the user edge (None when no probe ran)."""
    if not msg.valid:
        return None
    out: dict[str, float | None] = {}
    for key in IDENTIFIED_KEYS:
        value = float(getattr(msg, key))
        out[key] = value if math.isfinite(value) else None
    after = math.degrees(msg.theta_after_probe)
    out["theta_after_probe_deg"] = after if math.isfinite(after) else None
    return out


def describe(result: dict[str, Any]) -> str:
    """Human-readable lines for a result dict."""
    verdict = "success" if result["success"] else \
        f"{result['outcome']} ({result['reason']}, {result['final_phase']})"
    lines = [f"regrasp: {verdict}: {result['message']}"]

    def show(label: str, key: str, fmt: str) -> None:
        if result.get(key) is not None:
            lines.append(f"  {label:<26}{format(result[key], fmt)}")

    show("final theta [deg]", "theta_final_deg", ".3f")
    show("final theta_dot [rad/s]", "theta_dot_final", ".4f")
    show("catch time [s]", "catch_time_s", ".3f")
    show("pitch [deg]", "pitch_deg", ".1f")
    show("peak pivot accel [m/s^2]", "peak_pivot_acceleration", ".1f")
    show("E - E_d at catch [J]", "energy_error_final_J", ".5f")
    show("peak joint speed / limit", "peak_joint_speed_ratio", ".3f")
    show("peak joint effort / limit", "peak_joint_effort_ratio", ".3f")
    found = result.get("identified")
    if found:
        lines.append(f"  {'identified bar':<26}m {found['mass']:.4f} +- {found['mass_sigma']:.1e} "
                     f"kg, I {found['inertia']:.3e} +- {found['inertia_sigma']:.1e} kg m^2, "
                     f"l {found['com_offset']:.4f} +- {found['com_offset_sigma']:.1e} m, "
                     f"nu {found['nu']:.2e} +- {found['nu_sigma']:.1e} m")
        lines.append(f"  {'probe':<26}{found['probe_time_s']:.3f} s, "
                     f"{found['probe_travel_m']:.3f} m, left the bar at "
                     f"{found['theta_after_probe_deg']:.2f} deg")
    if result.get("limiting_joint"):
        lines.append(f"  {'limiting joint':<26}{result['limiting_joint']}")
    if result.get("bag"):
        recorded = "" if result.get("recorded") else " (incomplete)"
        lines.append(f"  {'bag':<26}{result['bag']}{recorded}")
    return "\n".join(lines)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="regrasp", description=__doc__.split("\n")[0])
    p.add_argument("--from", dest="theta_from", type=float, required=True, metavar="DEG",
                   help="initial bar angle relative to the gripper, deg")
    p.add_argument("--to", dest="theta_to", type=float, required=True, metavar="DEG",
                   help="goal bar angle relative to the gripper, deg")
    p.add_argument("--pitch", type=float, default=None, metavar="DEG",
                   help="gripper pitch, deg (default: chosen automatically)")
    p.add_argument("--timeout", type=float, default=0.0, metavar="S",
                   help="sim-time limit of the regrasp, s (default: configured)")
    p.add_argument("--json", action="store_true", help="print one JSON object last")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    rclpy.init()
    node = rclpy.create_node("regrasp_client")
    try:
        response = call(node, build_request(args.theta_from, args.theta_to, args.pitch,
                                            timeout=args.timeout))
    except KeyboardInterrupt:
        return 130
    except CallError as exc:
        print(f"regrasp: {exc}", file=sys.stderr)
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    result = as_dict(response)
    print(describe(result))
    if args.json:
        print(json.dumps(result))
    return 0 if result["success"] else 1


if __name__ == "__main__":
    sys.exit(main())
