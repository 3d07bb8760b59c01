"""``scripts/demo``: the main job. Start the graph, regrasp once through the supervisor, stop.

With no arguments it runs the paper's first case: 80 deg -> -110 deg at pitch 130 deg,
Gamma = 80, delta = 5 (config/controller.yaml), friction on, on the UR5 with its URDF
limits enforced (``--ideal-arm``: the paper's ideal arm). It starts the simulator, the
controller and the supervisor as processes (the simulator hosts the bag recorder;
``--recorder dds``: a ``bag_recorder`` process instead), requests the regrasp over
``/swingup/regrasp``, prints the result, and stops every node (SIGINT first, so the bag is
finalised). Ctrl-C or SIGTERM at any moment does the same. Exit code 0 only on success.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from graph import Graph

from swingup_bringup.nodes import (
    arm_profiles,
    check_true_bar,
    free_running_profiles,
    friction_profiles,
    graph_nodes,
    gripper_profiles,
    rate_overrides,
    recorder_profiles,
    ros_value,
    true_bar_files,
)
from swingup_supervisor.regrasp_client import as_dict, build_request, call, describe
from swingup_supervisor.service_call import CallError

PAPER_CASE = (80.0, -110.0, 130.0)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="demo", description=__doc__.split("\n")[0])
    p.add_argument("--from", dest="theta_from", type=float, metavar="DEG",
                   help=f"initial bar angle, deg (default {PAPER_CASE[0]:g})")
    p.add_argument("--to", dest="theta_to", type=float, metavar="DEG",
                   help=f"goal bar angle, deg (default {PAPER_CASE[1]:g})")
    p.add_argument("--pitch", type=float, metavar="DEG",
                   help="gripper pitch, deg (default: the paper's 130 for the paper's case, "
                        "else chosen automatically)")
    p.add_argument("--bag", type=Path, metavar="DIR",
                   help="episode bag directory (default: bags/<episode name>)")
    p.add_argument("--no-bag", action="store_true", help="do not record")
    p.add_argument("--recorder", choices=("in_process", "dds"), default="in_process",
                   help="in_process: the simulator hosts the bag recorder (record_in_process, "
                        "the default), its 1 kHz topics reach the bag without a DDS reader; "
                        "dds: the bag_recorder node in a process of its own, a DDS reader of "
                        "every topic (for comparison)")
    p.add_argument("--friction", choices=("on", "off"), default="on",
                   help="torsional friction at the pivot (default on, the paper's model)")
    p.add_argument("--ideal-arm", action="store_true",
                   help="the paper's ideal arm: the simulator enforces none of the UR5's "
                        "URDF limits (no torque saturation, no protective stop: sim.limits "
                        "none) and the controller runs the law and planner that ignore them "
                        "(controller.arm_limits none); the paper's case then catches at "
                        "~0.33 s. Default: the UR5 with its limits")
    p.add_argument("--control-dt", type=float, metavar="S",
                   help="control period of the graph, s (0.002: a UR5 e-Series' 500 Hz, "
                        "0.008: a CB3's 125 Hz; default the shipped 0.001)")
    p.add_argument("--ideal-gripper", action="store_true",
                   help="the paper's gripper: its force changes at once (sim.gripper ideal) "
                        "and the controller plans for no lag or delay "
                        "(controller.gripper_tau_s 0, controller.gripper_delay_s 0). Default: "
                        "the gripper as an actuator (config/sim.yaml sim.gripper_*)")
    p.add_argument("--free-running", action="store_true",
                   help="the simulator runs in real time holding the last command (a robot "
                        "driver), the controller answers the newest state behind the EKF "
                        "(the node table's free_running profile). Default: lockstep")
    p.add_argument("--true-bar", type=Path, metavar="FILE",
                   help="a bar parameter file in config/bar.yaml's layout (bar.* keys) for "
                        "the simulator only: the 'unknown bar' the controller, which keeps "
                        "config/bar.yaml, does not know (as the launch file's true_bar:=FILE)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--identify", action="store_true",
                       help="identify the bar on the robot first (controller.identify true: "
                            "the probe of config/identification.yaml, then the regrasp "
                            "planned with what it found, from where it left the bar)")
    which.add_argument("--no-identify", action="store_true",
                       help="plan with config/bar.yaml as the paper does "
                            "(controller.identify false, config/controller.yaml's default)")
    p.add_argument("--json", action="store_true",
                   help="last line: one JSON object with the result")
    return p


def resolve_case(args: argparse.Namespace) -> tuple[float, float, float | None]:
    theta_from = PAPER_CASE[0] if args.theta_from is None else args.theta_from
    theta_to = PAPER_CASE[1] if args.theta_to is None else args.theta_to
    pitch = args.pitch
    if pitch is None and args.theta_from is None and args.theta_to is None:
        pitch = PAPER_CASE[2]
    return theta_from, theta_to, pitch


def _raise_interrupt(_sig: int, _frame: object) -> None:
    raise KeyboardInterrupt


def start_graph(graph: Graph, args: argparse.Namespace) -> None:
    # --friction off is the node table's friction_off profile (as the launch file's
    # friction:=false): no kinetic friction in the simulator and the paper's bare law;
    # --ideal-arm its ideal_arm profile (ideal_arm:=true): no URDF limits on either side;
    # --ideal-gripper its ideal_gripper profile (ideal_gripper:=true): the instant force.
    # --recorder dds / --no-bag: the table's recorder_dds / recorder_off profile (recorder:=).
    recorder = "off" if args.no_bag else args.recorder
    profiles = (*friction_profiles(args.friction), *arm_profiles(args.ideal_arm),
                *gripper_profiles(args.ideal_gripper), *free_running_profiles(args.free_running),
                *recorder_profiles(recorder))

    def rate(node: str) -> list[str]:
        return [f"{k}:={ros_value(v)}" for k, v in rate_overrides(node, args.control_dt).items()]

    sup_params = [f"record_episodes:={'false' if args.no_bag else 'true'}"]
    if args.bag is not None:
        sup_params.append(f"first_bag_path:={args.bag.resolve()}")
    params = {"supervisor": sup_params,
              "controller": (["controller.identify:=false"] if args.no_identify else
                             ["controller.identify:=true"] if args.identify else [])}
    for name in graph_nodes(recorder):
        graph.start(name, profiles=profiles, params=[*rate(name), *params.get(name, [])],
                    files=true_bar_files(name, args.true_bar))


def run(args: argparse.Namespace) -> int:
    theta_from, theta_to, pitch = resolve_case(args)
    logs = Path(tempfile.mkdtemp(prefix="swingup-demo-"))
    pitch_text = "automatic" if pitch is None else f"{pitch:g} deg"
    arm = "the ideal arm (no limits)" if args.ideal_arm else "the UR5 with its URDF limits"
    gripper = "the ideal gripper" if args.ideal_gripper else "the gripper with its lag"
    print(f"demo: regrasp {theta_from:g} deg -> {theta_to:g} deg, pitch {pitch_text}, "
          f"friction {args.friction}, {arm}, {gripper}"
          + (f", true bar {args.true_bar}" if args.true_bar else "")
          + f"; node logs in {logs}", flush=True)
    graph = Graph(log_dir=logs)
    result = None
    try:
        start_graph(graph, args)
        print("demo: nodes started; waiting for the supervisor", flush=True)
        rclpy.init()
        node = rclpy.create_node("demo_client")
        t0 = time.monotonic()
        try:
            supervisor = next(p for p in graph.processes if p.name == "supervisor")
            result = as_dict(call(node, build_request(theta_from, theta_to, pitch),
                                  starting=supervisor.alive))
        except CallError as exc:
            print(f"demo: {exc}", file=sys.stderr)
            _show_dead(graph)
        else:
            print(describe(result))
            print(f"demo: the regrasp took {time.monotonic() - t0:.1f} s of wall time",
                  flush=True)
        finally:
            node.destroy_node()
    except KeyboardInterrupt:
        print("\ndemo: interrupted; stopping the nodes", file=sys.stderr, flush=True)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # one clean stop, not two
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        rclpy.try_shutdown()
        codes = graph.stop()
        bad = {k: v for k, v in codes.items() if v not in (0, -2, 130)}
        print("demo: nodes stopped" + (f" (exit codes {bad})" if bad else ""), flush=True)
    if args.json:
        print(json.dumps(result if result is not None else {
            "success": False, "message": "no result (interrupted or no supervisor)",
            "theta_final_deg": None, "theta_dot_final": None, "catch_time_s": None,
            "pitch_deg": pitch, "bag": None, "peak_joint_speed_ratio": None,
            "peak_joint_effort_ratio": None, "limiting_joint": None, "identified": None}))
    return 0 if result is not None and result["success"] else 1


def _show_dead(graph: Graph) -> None:
    for process in graph.processes:
        if not process.alive() and process.log_path is not None:
            tail = process.log_path.read_text().splitlines()[-5:]
            print(f"demo: {process.name} exited ({process.proc.returncode}):\n  " +
                  "\n  ".join(tail), file=sys.stderr)


def main() -> int:
    cli = parser()
    args = cli.parse_args()
    if args.true_bar is not None:
        try:  # a bad file is a usage error, before any node starts
            args.true_bar = check_true_bar(args.true_bar)
        except ValueError as exc:
            cli.error(str(exc))
    signal.signal(signal.SIGTERM, _raise_interrupt)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())

