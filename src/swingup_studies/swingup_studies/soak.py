"""``scripts/soak``: many regrasps back-to-back through the service, recorder on, and a
report on what the nodes' processes gained on the way (memory, file handles, threads).

The library of ``scripts/soak`` (its thin entry point); the nodes start through the
project's launcher ``scripts/lib/graph.py`` (``bench.tools``).

    scripts/soak [--count 200] [--baseline 20] [--json]

Every regrasp is feasible (the paper's two cases at their pitch, alternating), so every one
must succeed. Resident memory of each node at regrasp ``--baseline`` and at the end must
differ by less than 10 %, and open files and threads must not grow. Exit code 0 only when
all of that holds. Ctrl-C stops early, still reporting what was measured.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import psutil

from swingup_studies.bench import tools

CASES = ((80.0, -110.0, 130.0), (-80.0, 110.0, 130.0))
MEMORY_GROWTH_LIMIT = 0.10


def usage(proc: psutil.Process) -> dict[str, float]:
    """What one node process holds now: resident memory (MiB), open fds, threads."""
    with proc.oneshot():
        return {"rss_mib": proc.memory_info().rss / 2**20, "fds": proc.num_fds(),
                "threads": proc.num_threads()}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="soak", description=__doc__.split("\n")[0])
    p.add_argument("--count", type=int, default=200, help="regrasps to run (default 200)")
    p.add_argument("--baseline", type=int, default=20,
                   help="regrasp after which the baseline is taken (default 20)")
    p.add_argument("--bags", type=Path, help="episode bag directory (default: a temp dir)")
    p.add_argument("--json", action="store_true", help="last line: the report as JSON")
    return p


def _raise_interrupt(_sig: int, _frame: object) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> dict:
    import rclpy

    from swingup_supervisor.regrasp_client import as_dict, build_request, call
    from swingup_supervisor.service_call import CallError

    bags = args.bags or Path(tempfile.mkdtemp(prefix="swingup-soak-"))
    launcher = tools("graph")
    graph = launcher.Graph(log_dir=bags / "logs")
    report: dict = {"regrasps": 0, "failures": [], "bags": str(bags)}
    try:
        # The node table's default graph: the simulator hosts the recorder (issue 14).
        for name in launcher.graph_nodes():
            graph.start(name, params=[f"bag_dir:={bags}"] if name == "supervisor" else [])
        procs = {p.name: psutil.Process(p.proc.pid) for p in graph.processes}
        rclpy.init()
        node = rclpy.create_node("soak_client")
        baseline: dict | None = None
        t0 = time.monotonic()
        for k in range(1, args.count + 1):
            theta_from, theta_to, pitch = CASES[k % len(CASES)]
            try:
                result = as_dict(call(node, build_request(theta_from, theta_to, pitch)))
            except CallError as exc:
                result = {"success": False, "message": str(exc)}
            report["regrasps"] = k
            if not result["success"]:
                report["failures"].append({"regrasp": k, "message": result["message"]})
            if k == min(args.baseline, args.count):
                baseline = {n: usage(p) for n, p in procs.items()}
            rate = k / (time.monotonic() - t0)
            print(f"\rsoak: {k}/{args.count} regrasps, {len(report['failures'])} failed, "
                  f"{rate:.2f}/s", end="", file=sys.stderr, flush=True)
        print(file=sys.stderr)
        node.destroy_node()
        final = {n: usage(p) for n, p in procs.items()}
        report["nodes"] = _growth(baseline or final, final)
    except KeyboardInterrupt:
        print("\nsoak: interrupted", file=sys.stderr)
        report["interrupted"] = True
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        rclpy.try_shutdown()
        graph.stop()
    return report


def _growth(before: dict, after: dict) -> dict:
    rows = {}
    for name in before:
        b, a = before[name], after[name]
        rows[name] = {
            "rss_mib_baseline": round(b["rss_mib"], 1), "rss_mib_final": round(a["rss_mib"], 1),
            "rss_growth": round(a["rss_mib"] / b["rss_mib"] - 1.0, 4),
            "fds": [b["fds"], a["fds"]], "threads": [b["threads"], a["threads"]],
        }
    return rows


def verdict(report: dict) -> list[str]:
    """Why the soak failed (empty: it passed)."""
    problems = [f"{len(report['failures'])} regrasp(s) failed"] if report["failures"] else []
    for name, row in report.get("nodes", {}).items():
        if row["rss_growth"] >= MEMORY_GROWTH_LIMIT:
            problems.append(f"{name}: memory grew {row['rss_growth']:.1%}")
        if row["fds"][1] > row["fds"][0]:
            problems.append(f"{name}: open files {row['fds'][0]} -> {row['fds'][1]}")
        if row["threads"][1] > row["threads"][0]:
            problems.append(f"{name}: threads {row['threads'][0]} -> {row['threads'][1]}")
    if report.get("interrupted"):
        problems.append("interrupted")
    return problems


def print_report(report: dict) -> None:
    print(f"soak: {report['regrasps']} regrasps, {len(report['failures'])} failed "
          f"(bags in {report['bags']})")
    for failure in report["failures"][:10]:
        print(f"  regrasp {failure['regrasp']}: {failure['message']}")
    if report.get("nodes"):
        print(f"  {'node':<14}{'RSS base MiB':>13}{'RSS end MiB':>12}{'growth':>9}"
              f"{'fds':>10}{'threads':>10}")
        for name, row in report["nodes"].items():
            print(f"  {name:<14}{row['rss_mib_baseline']:>13.1f}{row['rss_mib_final']:>12.1f}"
                  f"{row['rss_growth']:>9.1%}{_pair(row['fds']):>10}"
                  f"{_pair(row['threads']):>10}")


def _pair(values: list[int]) -> str:
    return f"{values[0]}->{values[1]}"


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.count < 1 or not args.baseline >= 1:
        print("soak: --count and --baseline must be >= 1", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _raise_interrupt)
    report = run(args)
    problems = verdict(report)
    report["passed"], report["problems"] = not problems, problems
    print_report(report)
    print("soak: PASSED" if not problems else "soak: FAILED: " + "; ".join(problems))
    if args.json:
        print(json.dumps(report))
    return 0 if not problems else 1


if __name__ == "__main__":
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    sys.exit(main())
