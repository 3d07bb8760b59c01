"""``scripts/bench``: how fast the regrasp runs, each figure against a limit of the same run.

The library of ``scripts/bench`` (its thin entry point). The graph sections start the nodes
through the project's launcher, ``scripts/lib/graph.py`` (and take their domain through
``scripts/lib/domains.py``), found under ``$SWINGUP_ROOT``: see :func:`tools`.

    scripts/bench [--json] [--rounds N] [--only plan,lib,ros,latency,batch,sweep]

0. ``plan``: planning one request (issue 12), ``request.plan`` as the supervisor and the
   studies call it (pitch selection, pivot placement, their model rollouts; no cache), for
   the paper's first case with automatic pitch and at its 130 deg, rounds interleaved
   (automatic then fixed, fixed then automatic, ...): the median and the max in ms. Goal:
   every plan under 1 s.

1. ``lib``: the library closed loop (Simulator + RegraspController, no ROS) of the paper's
   first case (80 -> -110 deg at pitch 130 deg, friction on, physics as configured): CPU
   seconds of this process per simulated second, and its ratio to the bare Pinocchio
   calls of the same number of substeps (the joint Jacobians with their time variation,
   the frame Jacobian and its time variation, RNEA, ABA), timed in a tight loop on the
   same model and on the states of that very regrasp. Goal: within 2.5x (issue 14). CPU
   time (``time.process_time``), not wall time: both sides are one thread of this
   process, and on a shared machine the wall clock also counts the other tenants' turns
   (rounds of the same regrasp ranged 1.4-30 s wall at load 3-6).
2. ``ros``: the node graph in lockstep at 1 kHz (simulator, controller, supervisor, and the
   bag recorder or not), one regrasp at a time through ``/swingup/regrasp``: the real-time
   factor from IMPACT to DONE (wall times: the DDS source stamps of the controller's phase
   events), against the round-trip rate of a bare rclpy ping-pong between two processes
   (ObjectState out, GripperCommand back, reliable, the nodes' EventsExecutor),
   rounds interleaved. Goals: RTF >= 1 with the recorder, >= 70 % of the ping-pong rate, and
   recording costs at most 10 % of the step rate. ``--recorder in_process`` (the default):
   the recording graph's simulator hosts the recorder (``record_in_process``, issue 14), and
   a third graph with the stand-alone recorder over DDS runs in the same rounds
   (``ros_recorder_dds_over_off``), so both recording paths are measured in one run;
   ``--recorder dds``: the recording graph is the stand-alone one (as before issue 14).
3. ``latency``: the graph free-running (the node table's ``free_running`` profile, issue 14:
   the simulator in real time holding the last command, the controller answering the
   newest state behind the EKF), ``--free-rounds`` regrasps (20): how many succeed, the
   state publication (its DDS source stamp) to the command's reception (the bench's own
   DDS reception stamp of the answer with the same step), p50 and p99, and the deadline
   misses per regrasp (states answered a period late or more, or never). Goal: 19 of 20.
   ``--control-dt`` sets the period of this graph and of ``ros``'s (500 Hz: 0.002).
4. ``batch``: regrasps per second (plan + closed loop, no ROS) with one worker process per
   core, and the scaling from 1 to 2 processes. Goal: >= 1.8x.
5. ``sweep``: the sweep's regrasps per second (pairs of the 30 deg grid, each planned cold)
   in the process pool, on a LocalCluster of 1 Dask worker and on one of 2 (issue 17),
   rounds interleaved. Goal: Dask with 2 workers at >= 90 % of the pool.

Every process runs with discovery on loopback and a ROS_DOMAIN_ID of this run's own (held by
a lock file in 100..199, clear of the tests' 10..99). The machine is shared: rounds are
interleaved (ABBA for the two graphs); a rate is the best round, the library ratio best over
best, the graph's ratios the median of each round's own ratio (figures measured back to back
share the load of the moment). Every node's CPU per step is reported with them (where the
time goes). ``--json``: one JSON object on the last line; exit 0 when every goal is met, 1
when one is missed, 2 when a section could not run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import multiprocessing as mp
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

D = math.radians
PAPER_CASE = (80.0, -110.0, 130.0)  # deg: from, to, pitch
#: How a bench graph records: in the simulator's process, a bag_recorder over DDS, or not.
RECORDERS = ("in_process", "dds", "off")
GOALS = {
    "plan_auto_pitch_max_ms": ("<", 1000.0),
    "plan_pitch130_max_ms": ("<", 1000.0),
    # Issue 14's figures (on a 2-core machine at 1.6 s per 5M-iteration Python loop).
    "lib_ratio_to_bare_pinocchio": ("<=", 2.5),
    "ros_rtf_recorder_on": (">=", 1.0),
    "ros_fraction_of_pingpong": (">=", 0.60),
    "ros_recorder_on_over_off": (">=", 0.95),
    "latency_successes": (">=", 19.0),  # issue 14: of 20 free-running regrasps
    "batch_scaling_2_over_1": (">=", 1.8),
    "sweep_dask_2_over_pool": (">=", 0.90),  # issue 17: Dask's overhead at most 10 %
}


def progress(text: str) -> None:
    print(f"bench: {text}", flush=True)


def tools(name: str) -> Any:
    """``graph`` or ``domains`` of ``$SWINGUP_ROOT/scripts/lib`` (the launcher stand-in of
    this machine, not part of an installed package; ``scripts/_env.sh`` sets SWINGUP_ROOT),
    with a one-line error when there is none. The path goes into this process's
    ``sys.path`` only, not into the environment the nodes inherit."""
    import importlib

    root = os.environ.get("SWINGUP_ROOT")
    lib = str(Path(root) / "scripts" / "lib") if root else None
    if lib and lib not in sys.path:
        sys.path.append(lib)
    try:
        return importlib.import_module(name)
    except ImportError:
        raise SystemExit(f"bench: no scripts/lib/{name}.py (SWINGUP_ROOT={root or 'unset'}): "
                         "run this through scripts/bench or scripts/soak") from None


# --------------------------------------------------------------------------- 0. planning


#: The planning section's requests: (key, from, to, pitch or None = automatic), deg.
PLAN_CASES = (("auto_pitch", 80.0, -110.0, None), ("pitch130", 80.0, -110.0, 130.0))


def bench_plan(rounds: int) -> dict[str, Any]:
    """Wall time of planning one request, per case of :data:`PLAN_CASES`, ``rounds`` each."""
    from swingup_controller.config import ControllerConfig
    from swingup_core.bar import BarParams
    from swingup_sim.simulator import SimConfig
    from swingup_studies import headless

    # headless's call of request.plan (the arm's travel, the simulator's friction, as the
    # supervisor's), without the lru_cache the sweeps use: every call plans.
    planner = headless._plan_cached.__wrapped__
    bar, cfg, sim_cfg = BarParams(), ControllerConfig(), SimConfig()

    def once(case: tuple) -> tuple[float, Any]:
        _, theta_from, theta_to, pitch = case
        t0 = time.perf_counter()
        result = planner(D(theta_from), D(theta_to), None if pitch is None else D(pitch), bar,
                         cfg, sim_cfg)
        return time.perf_counter() - t0, result

    results = {case[0]: once(case)[1] for case in PLAN_CASES}  # warm: the model, imports
    times: dict[str, list[float]] = {case[0]: [] for case in PLAN_CASES}
    for r in range(rounds):
        order = PLAN_CASES if r % 2 == 0 else PLAN_CASES[::-1]
        for case in order:
            wall, results[case[0]] = once(case)
            times[case[0]].append(wall)
        progress(f"plan round {r + 1}/{rounds}: " + ", ".join(
            f"{key} {v[-1] * 1e3:.0f} ms" for key, v in times.items()))
    out: dict[str, Any] = {"plan_rounds": rounds}
    for key, walls in times.items():
        result = results[key]
        refused = isinstance(result, Exception)
        out[f"plan_{key}_median_ms"] = statistics.median(walls) * 1e3
        out[f"plan_{key}_max_ms"] = max(walls) * 1e3
        out[f"plan_{key}_pitch_deg"] = None if refused else math.degrees(result.pitch)
        out[f"plan_{key}_refused"] = str(result) if refused else None
    return out


# --------------------------------------------------------------------------- 1. library


def _library():
    """What a library regrasp needs: the bar, the configs, a plan of the paper's case."""
    from swingup_controller.config import ControllerConfig
    from swingup_controller.limits import ArmSpec
    from swingup_controller.request import plan
    from swingup_core.bar import BarParams
    from swingup_sim.simulator import SimConfig, Simulator
    from swingup_studies.headless import travel_function

    bar, cfg = BarParams(), ControllerConfig()
    sim = Simulator(bar, SimConfig())
    sim_cfg = sim.cfg
    # As headless.plan_regrasp, uncached (the plan's time is measured): with the arm, so the
    # plan and the goal carry the arm's line and the controller respects the UR5's limits.
    arm = ArmSpec(sim_cfg.gripper_length, sim_cfg.singularity_margin, bar.gravity)
    travel = travel_function(sim_cfg)

    def make_plan(theta_from: float, theta_to: float, pitch: float):
        return plan(D(theta_from), D(theta_to), D(pitch), 0.0, 0.0, 0.0, 0.0, bar, cfg, travel,
                    friction=sim_cfg.friction_enabled, arm=arm)

    return bar, cfg, sim, make_plan


def closed_loop(sim, bar, cfg, regrasp, observer=None):
    """One regrasp on the library: reset the simulator at the plan's start, run to the end."""
    from swingup_controller.algorithm import RegraspController, RegraspGoal
    from swingup_controller.rollout import run

    sim.reset(regrasp.theta_initial, regrasp.pitch, regrasp.theta_goal, regrasp.pivot_x)
    # With the arm's line (goal_fields): the controller then runs the law that respects the
    # UR5's limits, which the simulator enforces (without it: the ideal arm's law, which
    # the limited plant cannot follow, and no catch).
    goal = RegraspGoal(sim.state.episode, regrasp.theta_goal, regrasp.pitch, regrasp.gain,
                       regrasp.impact, regrasp.tolerance, regrasp.timeout,
                       **regrasp.goal_fields())
    limit = regrasp.timeout + cfg.settle_timeout_s + 1.0
    return run(RegraspController(bar, cfg), sim, goal, limit, observer)


def _headless_runner():
    """``swingup_studies.headless.run_regrasp`` if that module exists (else None)."""
    try:
        from swingup_studies.headless import run_regrasp
    except ImportError:
        return None
    return run_regrasp


def bench_library(rounds: int) -> dict[str, Any]:
    import numpy as np
    import pinocchio as pin

    bar, cfg, sim, make_plan = _library()
    regrasp = make_plan(*PAPER_CASE)
    # The states of one regrasp, substep by substep, for the bare calls.
    states: list[tuple[np.ndarray, np.ndarray]] = []
    substep = sim._substep

    def recording(a: float, fn: float) -> None:
        states.append((sim._q.copy(), sim._v.copy()))
        substep(a, fn)

    sim._substep = recording
    result = closed_loop(sim, bar, cfg, regrasp)
    del sim._substep
    sim_seconds = sim.state.t
    n = len(states)
    if result.phase.name != "DONE":
        raise RuntimeError(f"the library regrasp did not succeed: {result.text}")
    model, data, fid = sim._model, sim._data, sim._fid
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    zeros = np.zeros(model.nv)

    def bare() -> float:
        t0 = time.process_time()
        for q, v in states:
            pin.computeJointJacobiansTimeVariation(model, data, q, v)
            pin.getFrameJacobian(model, data, fid, lwa)
            pin.getFrameJacobianTimeVariation(model, data, fid, lwa)
            pin.rnea(model, data, q, v, zeros)
            pin.aba(model, data, q, v, zeros)
        return time.process_time() - t0

    runner = _headless_runner()

    def loop() -> float:
        """One regrasp: ``headless.run_regrasp`` (plan cached) if present, else ours."""
        t0 = time.process_time()
        if runner is not None:
            row = runner(*(D(x) for x in PAPER_CASE))
            if row["outcome"] != "success" or abs(row["sim_time_s"] - sim_seconds) > 1e-9:
                raise RuntimeError(f"headless.run_regrasp: {row['outcome']}, {row['reason']}, "
                                   f"{row['sim_time_s']} s (ours {sim_seconds} s)")
        else:
            closed_loop(sim, bar, cfg, regrasp)
        return time.process_time() - t0

    loop()  # warm (the headless plan cache)
    loops, bares = [], []
    for i in range(rounds):
        loops.append(loop())
        bares.append(bare())
        progress(f"lib round {i + 1}/{rounds}: regrasp {loops[-1] * 1e3:.1f} ms CPU for "
                 f"{sim_seconds:.3f} s sim ({n} substeps), bare Pinocchio calls "
                 f"{bares[-1] * 1e3:.1f} ms")
    t_plan = min(_timed(lambda: make_plan(*PAPER_CASE)) for _ in range(3))
    best_loop, best_bare = min(loops), min(bares)
    out = {
        "lib_cpu_per_sim_s": best_loop / sim_seconds,
        "lib_bare_pinocchio_cpu_per_sim_s": best_bare / sim_seconds,
        "lib_ratio_to_bare_pinocchio": best_loop / best_bare,
        "lib_us_per_substep": best_loop / n * 1e6,
        "lib_bare_us_per_substep": best_bare / n * 1e6,
        "lib_regrasp_sim_s": sim_seconds,
        "lib_substeps": n,
        "lib_plan_ms": t_plan * 1e3,
        "lib_headless_module": runner is not None,
        "lib_ratio_median": statistics.median(a / b for a, b in zip(loops, bares, strict=True)),
    }
    out.update(_library_split(sim, bar, cfg, regrasp))
    return out


def _cpu_seconds(pids) -> float:
    """User + system CPU seconds of the processes ``pids`` so far."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for pid in pids:
        with contextlib.suppress(OSError, IndexError, ValueError):
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
    return total


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _library_split(sim, bar, cfg, regrasp) -> dict[str, float]:
    """Where the library loop's time goes: controller update vs simulator step (best of 3)."""
    from swingup_controller.algorithm import RegraspController, RegraspGoal

    best = (math.inf, math.inf, 0)
    for _ in range(3):
        sim.reset(regrasp.theta_initial, regrasp.pitch, regrasp.theta_goal, regrasp.pivot_x)
        ctl = RegraspController(bar, cfg)
        ctl.arm(RegraspGoal(sim.state.episode, regrasp.theta_goal, regrasp.pitch,
                            **regrasp.goal_fields()))
        t_ctl = t_sim = 0.0
        steps = 0
        clock = time.perf_counter
        while True:
            state = sim.state
            t0 = clock()
            cmd = ctl.update(state.plant_state())
            t1 = clock()
            if cmd.phase.name in ("DONE", "ABORTED"):
                break
            sim.step(cmd.pivot_acceleration, cmd.normal_force)
            t_sim += clock() - t1
            t_ctl += t1 - t0
            steps += 1
        if t_ctl + t_sim < sum(best[:2]):
            best = (t_ctl, t_sim, steps)
    t_ctl, t_sim, steps = best
    return {"lib_controller_us_per_step": t_ctl / steps * 1e6,
            "lib_simulator_us_per_step": t_sim / steps * 1e6}


# --------------------------------------------------------------------------- 4. batch


_worker: dict[str, Any] = {}


def _batch_init() -> None:
    if _headless_runner() is None:
        bar, cfg, sim, make_plan = _library()
        _worker.update(bar=bar, cfg=cfg, sim=sim, make_plan=make_plan)
    for i in range(len(BATCH_CASES)):
        _batch_job(i)  # warm: imports, the model, the plans


#: The batch's cases (deg): the paper's two, each way from both ends of the travel.
BATCH_CASES = [(80.0, -110.0, 130.0), (-80.0, 110.0, 130.0)]


def _batch_job(i: int) -> bool:
    case = BATCH_CASES[i % len(BATCH_CASES)]
    runner = _headless_runner()
    if runner is not None:
        return runner(*(D(x) for x in case))["outcome"] == "success"
    w = _worker
    regrasp = w["make_plan"](*case)
    return closed_loop(w["sim"], w["bar"], w["cfg"], regrasp).phase.name == "DONE"


def bench_batch(rounds: int, jobs: int) -> dict[str, Any]:
    cores = os.cpu_count() or 1
    ctx = mp.get_context("fork")
    rates: dict[int, list[float]] = {1: [], cores: []}
    cpu_busy: dict[int, float] = {}
    pools = {k: ctx.Pool(k, initializer=_batch_init) for k in sorted(rates)}
    try:
        for pool in pools.values():  # every worker initialised before the clock starts
            pool.map(_batch_job, range(len(pool._pool) * 2), chunksize=1)
        ok = True
        for r in range(rounds):
            for k, pool in pools.items():
                c0 = _cpu_seconds(p.pid for p in pool._pool)
                t0 = time.perf_counter()
                ok &= all(pool.map(_batch_job, range(jobs), chunksize=1))
                wall = time.perf_counter() - t0
                rates[k].append(jobs / wall)
                if rates[k][-1] >= max(rates[k]):  # the best round's use of the cores
                    cpu_busy[k] = (_cpu_seconds(p.pid for p in pool._pool) - c0) / wall
            progress(f"batch round {r + 1}/{rounds}: " + ", ".join(
                f"{k} process{'es' if k > 1 else ''} {v[-1]:.1f} regrasps/s"
                for k, v in rates.items()))
    finally:
        for pool in pools.values():
            pool.terminate()
            pool.join()
    one, all_cores = max(rates[1]), max(rates[cores])
    busy = cpu_busy[cores]
    return {
        "batch_cores": cores,
        "batch_regrasps_per_s": all_cores,
        "batch_regrasps_per_s_1_process": one,
        "batch_scaling_2_over_1": all_cores / one if cores >= 2 else None,
        "batch_all_succeeded": ok,
        # CPU seconds the workers got per wall second: < cores means others had the rest.
        "batch_cores_obtained": busy,
        "batch_cores_obtained_1_process": cpu_busy[1],
        # regrasps per CPU second, 2 processes over 1: ~1 = the work itself scales.
        "batch_cpu_efficiency_2_over_1": (all_cores / busy) / (one / cpu_busy[1]),
        "batch_jobs_per_round": jobs,
    }


# --------------------------------------------------------------------------- 5. sweep


def _sweep_job(task: tuple) -> dict:
    """One pair of the sweep as ``scripts/sweep`` runs it, planned cold (the sweep plans
    each pair once; a worker's plan cache must not favour the executor that ran it before)."""
    from swingup_studies import headless, sweep

    headless._plan_cached.cache_clear()
    return sweep.run_pair(task)


def _empty_job(_task: Any) -> dict:
    """A task that does nothing: what the executor itself costs per task."""
    return {"outcome": "success"}


def bench_sweep(rounds: int) -> dict[str, Any]:
    """The sweep's regrasps per second in the process pool (``--executor processes``), on a
    LocalCluster of 1 Dask worker and on one of 2 (``cluster.dask_map``, the studies' own
    code path), each started and warmed once, rounds interleaved in a rotating order."""
    import io
    from concurrent.futures import ProcessPoolExecutor

    from swingup_studies import cluster, sweep

    angles = sweep.grid(30.0)
    pairs = [(a, b, "none", None) for a in angles for b in angles]
    tasks = pairs[::len(pairs) // (8 * (os.cpu_count() or 1))]  # spread over the grid
    cores = os.cpu_count() or 1
    t0 = time.perf_counter()
    client2, cluster2 = cluster.local_cluster(cores)
    cluster.check_versions(client2, "bench")
    startup = time.perf_counter() - t0
    client1, cluster1 = cluster.local_cluster(1)
    # spawned, as Dask's workers are (this process has the clusters' threads: no fork)
    pool = ProcessPoolExecutor(cores, mp_context=mp.get_context("spawn"),
                               initializer=cluster._ignore_sigint)

    def quiet() -> cluster.Progress:
        return cluster.Progress(len(tasks), "bench", stream=io.StringIO())

    runners = {
        "pool": lambda: list(pool.map(_sweep_job, tasks)),
        "dask_1": lambda: cluster.dask_map(_sweep_job, tasks, quiet(), client=client1)[0],
        "dask_2": lambda: cluster.dask_map(_sweep_job, tasks, quiet(), client=client2)[0],
    }
    rates: dict[str, list[float]] = {k: [] for k in runners}
    rows: dict[str, list] = {}
    try:
        for name, fn in runners.items():  # warm: imports, the model, every worker
            rows[name] = fn()
        for r in range(rounds):
            names = list(runners)
            names = names[r % len(names):] + names[:r % len(names)]
            for name in names:
                t0 = time.perf_counter()
                got = runners[name]()
                rates[name].append(len(tasks) / (time.perf_counter() - t0))
                if repr(got) != repr(rows[name]):  # repr: NaN == NaN
                    raise RuntimeError(f"sweep on {name}: other rows than its warm-up's")
            progress(f"sweep round {r + 1}/{rounds}: " + ", ".join(
                f"{k} {v[-1]:.2f}" for k, v in rates.items()) + " regrasps/s")
        # The executors' own cost per task, with tasks that do nothing (best of 3): less
        # at the mercy of the machine's load than the rates of whole regrasps.
        empty = list(range(400))
        t_pool = min(_timed(lambda: list(pool.map(_empty_job, empty))) for _ in range(3))
        t_dask = min(_timed(lambda: cluster.dask_map(_empty_job, empty, quiet(),
                                                     client=client2)) for _ in range(3))
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        for client, local in ((client1, cluster1), (client2, cluster2)):
            client.close()
            local.close()
    same = repr(rows["pool"]) == repr(rows["dask_1"]) == repr(rows["dask_2"])
    return {
        "sweep_pairs_per_round": len(tasks),
        "sweep_regrasps_per_s_pool": max(rates["pool"]),
        "sweep_regrasps_per_s_dask_1": max(rates["dask_1"]),
        "sweep_regrasps_per_s_dask_2": max(rates["dask_2"]),
        # each round's own ratio (measured back to back), median over the rounds
        "sweep_dask_2_over_pool": statistics.median(
            a / b for a, b in zip(rates["dask_2"], rates["pool"], strict=True)),
        "sweep_dask_2_over_1": statistics.median(
            a / b for a, b in zip(rates["dask_2"], rates["dask_1"], strict=True)),
        "sweep_dask_startup_s": startup,
        "sweep_pool_ms_per_empty_task": t_pool / len(empty) * 1e3,
        "sweep_dask_ms_per_empty_task": t_dask / len(empty) * 1e3,
        # Dask's cost per task over the pool's, against the pool's wall time per regrasp
        "sweep_dask_overhead_share": (t_dask - t_pool) / len(empty)
        * max(rates["pool"]),
        "sweep_same_rows_everywhere": same,
    }


# --------------------------------------------------------------------------- ROS plumbing


def claim_domain() -> int:
    """Lock a free ROS_DOMAIN_ID in 100..199 for this run (held until the process exits):
    no lock file held (the tests' scheme, :mod:`domains`) and no DDS participant on it."""
    return tools("domains").claim(100, 100, 100 + os.getpid() % 100, skip_bound=True)


def node_env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # never wider, whatever the caller set
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Ros:
    """One rclpy context, node and executor on a domain of this run (in the bench process)."""

    def __init__(self, domain: int, name: str, events: bool = False) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.experimental import EventsExecutor

        self.domain = domain
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        kind = EventsExecutor if events else SingleThreadedExecutor
        self.executor = kind(context=self.context)
        self.executor.add_node(self.node)
        self.pollers: list = []  # called between two spins (at least every 10 ms then)

    def spin_until(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        step = 0.01 if self.pollers else 0.05
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=step)
            for poll in self.pollers:
                poll()
        return True

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.executor.shutdown()
            self.node.destroy_node()
            self.context.try_shutdown()


def rclpy_node(name: str, context):
    import rclpy

    return rclpy.create_node(name, context=context)


def _reliable(depth: int = 10, latched: bool = False):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class RosGraph:
    """The demo's graph on a domain of its own, plus the bench's client node on it."""

    def __init__(self, name: str, recorder: str, work: Path, sim_params: tuple[str, ...] = (),
                 controller_params: tuple[str, ...] = (), control_dt: float | None = None,
                 profiles: tuple[str, ...] = ()):
        """``recorder``: ``in_process`` (the simulator hosts it, ``record_in_process``),
        ``dds`` (the stand-alone bag_recorder process) or ``off``; ``control_dt``: the
        graph's control period, s (None: the shipped one); ``profiles``: the node table's
        (e.g. ``free_running``)."""
        from swingup_bringup.nodes import rate_overrides, ros_value

        Graph = tools("graph").Graph

        def rate(node: str) -> list[str]:
            return [f"{k}:={ros_value(v)}" for k, v in rate_overrides(node, control_dt).items()]

        if recorder not in RECORDERS:
            raise ValueError(f"recorder {recorder!r}: one of {', '.join(RECORDERS)}")
        self.name, self.recorder = name, recorder
        self.domain = claim_domain()
        self.bags = work / f"bags_{name}"
        self.graph = Graph(log_dir=work / f"logs_{name}", env=node_env(self.domain))
        hosted = "true" if recorder == "in_process" else "false"
        try:
            self.graph.start("simulator", profiles=profiles, params=[
                f"record_in_process:={hosted}", *rate("simulator"), *sim_params])
            self.graph.start("controller", profiles=profiles,
                             params=[*rate("controller"), *controller_params])
            if recorder == "dds":
                self.graph.start("bag_recorder", params=[f"bag_root:={self.bags}"])
            self.graph.start("supervisor", params=[
                f"record_episodes:={'false' if recorder == 'off' else 'true'}",
                f"bag_dir:={self.bags}"])
        except BaseException:
            self.graph.stop()
            raise
        self.ros = Ros(self.domain, f"bench_{name}")
        self.events: list[tuple[int, dict]] = []  # (DDS source stamp ns, phase event)
        self.cpu_at: dict[str, dict[str, float]] = {}
        from swingup_interfaces.msg import ControllerPhase
        from swingup_sim.config import SimConfig

        # Steps from the phases' sim stamps: one lockstep step per control period.
        self.control_dt = control_dt or SimConfig().control_dt
        # The publisher keeps depth 1; a deeper queue here loses no change between spins.
        self.ros.node.create_subscription(
            ControllerPhase, "/swingup/controller/phase", self._on_phase,
            _reliable(50, latched=True))

    def _on_phase(self, msg, info) -> None:
        from swingup_controller.algorithm import Phase

        event = {"phase": Phase(msg.phase).name, "episode": msg.episode,
                 "t": msg.stamp.sec + msg.stamp.nanosec * 1e-9}
        self.events.append((info["source_timestamp"], event))
        if event["phase"] in ("IMPACT", "DONE", "ABORTED"):  # CPU of the stepping
            self.cpu_at[event["phase"]] = self.cpu()

    def regrasp(self, case=PAPER_CASE, timeout: float = 120.0) -> dict[str, Any]:
        """One regrasp through the supervisor; its step rate from the phase events."""
        from swingup_interfaces.srv import Regrasp
        from swingup_supervisor.regrasp_client import as_dict, build_request

        client = self.ros.node.create_client(Regrasp, "/swingup/regrasp")
        try:
            if not client.wait_for_service(timeout_sec=60.0):
                raise RuntimeError(f"{self.name}: no /swingup/regrasp: {self.dead()}")
            self.events.clear()
            self.cpu_at.clear()
            t0 = time.monotonic()
            future = client.call_async(build_request(*case))
            if not self.ros.spin_until(future.done, timeout):
                raise RuntimeError(f"{self.name}: no answer within {timeout:g} s: {self.dead()}")
            wall_call = time.monotonic() - t0
        finally:
            self.ros.node.destroy_client(client)
        result = as_dict(future.result())
        self.ros.spin_until(lambda: self._event("DONE", "ABORTED") is not None, 2.0)
        start, end = self._event("IMPACT"), self._event("DONE", "ABORTED")
        out = {"success": result["success"], "message": result["message"],
               "wall_call_s": wall_call}
        steps = 0
        if start is not None and end is not None and end[1]["episode"] == start[1]["episode"]:
            steps = round((end[1]["t"] - start[1]["t"]) / self.control_dt)
        if steps > 0:
            if result["success"]:
                wall = (end[0] - start[0]) * 1e-9
                out.update(steps=steps, wall_s=wall, steps_per_s=steps / wall)
            cpu0 = self.cpu_at.get("IMPACT", {})
            cpu1 = self.cpu_at.get(end[1]["phase"], {})
            out["cpu_us_per_step"] = {k: (cpu1[k] - cpu0[k]) / steps * 1e6 for k in cpu0
                                      if k in cpu1}
        return out

    def _event(self, *phases: str):
        for stamp, event in self.events:
            if event.get("phase") in phases:
                return stamp, event
        return None

    def cpu(self) -> dict[str, float]:
        """CPU seconds (user + system) of each node process so far, and of this one."""
        out = {p.name: _cpu_seconds([p.proc.pid]) for p in self.graph.processes}
        out["bench (observer)"] = time.process_time()
        return out

    def dead(self) -> str:
        gone = [f"{p.name} exited {p.proc.returncode}" for p in self.graph.processes
                if not p.alive()]
        return "; ".join(gone) or "all nodes alive"

    def stop(self) -> None:
        self.ros.close()
        self.graph.stop()


# --------------------------------------------------------------------------- ping-pong


def echo_main() -> int:
    """The ping-pong's echo node (a process of its own) in the controller's role: answer
    each state with a command (header, step, episode copied) and nothing else, spun as the
    controller node spins (``ros_params.spin_events``)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from swingup_core.ros_params import spin_events as spin
    from swingup_interfaces.msg import GripperCommand, ObjectState

    rclpy.init()
    node = rclpy.create_node("bench_echo")
    pub = node.create_publisher(GripperCommand, "/bench/pong", _reliable())
    out = GripperCommand()

    def on_ping(msg: ObjectState) -> None:
        out.header = msg.header
        out.step, out.episode = msg.step, msg.episode
        pub.publish(out)

    node.create_subscription(ObjectState, "/bench/ping", on_ping, _reliable())
    with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException):
        spin(node)
    rclpy.try_shutdown()
    return 0


class PingPong:
    """A bare rclpy round trip between two processes: the middleware's own rate.

    This side plays the simulator (an ObjectState out), the echo process the controller (a
    GripperCommand back), both on rclpy's EventsExecutor as the two nodes are spun.
    """

    def __init__(self, work: Path) -> None:
        import subprocess

        from swingup_interfaces.msg import GripperCommand, ObjectState

        self.domain = claim_domain()
        self.log = open(work / "echo.log", "w")  # noqa: SIM115
        self.proc = subprocess.Popen([sys.executable, "-m", "swingup_studies.bench", "--echo"],
                                     env=node_env(self.domain), stdout=self.log,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        self.ros = Ros(self.domain, "bench_ping", events=True)
        self.msg = ObjectState()
        self.pub = self.ros.node.create_publisher(ObjectState, "/bench/ping", _reliable())
        self.ros.node.create_subscription(GripperCommand, "/bench/pong", self._on_pong,
                                          _reliable())
        self._got = -1
        self._target = -1
        ok = self.ros.spin_until(lambda: self.pub.get_subscription_count() > 0 and
                                 self.ros.node.count_publishers("/bench/pong") > 0, 60.0)
        if not ok:
            raise RuntimeError("the ping-pong echo process did not come up")

    def _on_pong(self, msg) -> None:
        self._got = msg.step
        if msg.step < self._target:
            self.msg.step = msg.step + 1
            self.pub.publish(self.msg)

    def rate(self, n: int = 2000, warm: int = 100) -> float:
        self._target = warm
        self._got = -1
        self.msg.step = 0
        self.pub.publish(self.msg)
        if not self.ros.spin_until(lambda: self._got >= warm, 30.0):
            raise RuntimeError("ping-pong: no answers")
        t0 = time.perf_counter()
        self._target = warm + n
        self.msg.step = warm + 1
        self.pub.publish(self.msg)
        if not self.ros.spin_until(lambda: self._got >= warm + n, 60.0):
            raise RuntimeError("ping-pong: the echo stopped answering")
        return n / (time.perf_counter() - t0)

    def stop(self) -> None:
        self.ros.close()
        tools("graph").stop_process(self.proc, 5.0)
        self.log.close()


# --------------------------------------------------------------------------- 2. lockstep


def bench_ros(rounds: int, work: Path, recorder: str = "in_process",
              control_dt: float | None = None) -> dict[str, Any]:
    """``on`` records as ``recorder`` says; ``dds`` (when ``on`` is in-process) is the
    stand-alone recorder's graph, the same rounds: both recording paths in one run.
    ``control_dt``: the graphs' control period (None: the shipped one)."""
    progress("ros: starting the graph with the recorder, the graph without, and the echo")
    graphs = {"on": RosGraph("on", recorder, work, control_dt=control_dt),
              "off": RosGraph("off", "off", work, control_dt=control_dt)}
    if recorder == "in_process":
        graphs["dds"] = RosGraph("dds", "dds", work, control_dt=control_dt)
    pingpong = None
    try:
        pingpong = PingPong(work)
        for name, g in graphs.items():  # warm: discovery, the recorder's subscriptions
            first = g.regrasp()
            if not first["success"]:
                raise RuntimeError(f"warm-up regrasp (recorder {name}) failed: "
                                   f"{first['message']}")
        time.sleep(1.0)  # the recorder discovers topics every 0.5 s: all of them now
        runs: dict[str, list[dict]] = {name: [] for name in graphs}
        pings: list[float] = []
        for r in range(rounds):
            pings.append(pingpong.rate())
            order = list(graphs.items()) if r % 2 == 0 else list(graphs.items())[::-1]
            for name, g in order:  # on-off, off-on, ...: no order effect in the ratios
                res = g.regrasp()
                if "steps_per_s" not in res:
                    raise RuntimeError(f"regrasp (recorder {name}) failed: {res['message']}")
                runs[name].append(res)
            rates = ", ".join(f"{name} {runs[name][-1]['steps_per_s']:.0f}" for name in runs)
            progress(f"ros round {r + 1}/{rounds}: ping-pong {pings[-1]:.0f} round trips/s, "
                     f"lockstep steps/s with the recorder {rates}")
    finally:
        if pingpong is not None:
            pingpong.stop()
        for g in graphs.values():
            g.stop()
    from swingup_controller.config import ControllerConfig

    period = control_dt or ControllerConfig().control_period_s
    on = max(x["steps_per_s"] for x in runs["on"])
    off = max(x["steps_per_s"] for x in runs["off"])
    ping = max(pings)
    best_on = max(runs["on"], key=lambda x: x["steps_per_s"])
    rate = {k: [x["steps_per_s"] for x in v] for k, v in runs.items()}
    # Ratios: the median of the rounds' own ratios (each round's figures were measured
    # back to back, so they share the machine's load of the moment); rates: the best round.
    dds = {}
    if "dds" in runs:
        dds = {
            "ros_rtf_recorder_dds": max(rate["dds"]) * period,
            "ros_recorder_dds_over_off": statistics.median(
                a / b for a, b in zip(rate["dds"], rate["off"], strict=True)),
            "ros_recorder_on_over_dds": statistics.median(
                a / b for a, b in zip(rate["on"], rate["dds"], strict=True)),
            "ros_cpu_us_per_step_recorder_dds": max(
                runs["dds"], key=lambda x: x["steps_per_s"])["cpu_us_per_step"],
        }
    return {
        "ros_recorder": recorder,
        "ros_control_dt_s": period,
        **dds,
        "ros_rtf_recorder_on": on * period,
        "ros_rtf_recorder_off": off * period,
        "ros_steps_per_s_recorder_on": on,
        "ros_steps_per_s_recorder_off": off,
        "ros_pingpong_round_trips_per_s": ping,
        "ros_fraction_of_pingpong": statistics.median(
            a / b for a, b in zip(rate["on"], pings, strict=True)),
        "ros_fraction_of_pingpong_recorder_off": statistics.median(
            a / b for a, b in zip(rate["off"], pings, strict=True)),
        "ros_recorder_on_over_off": statistics.median(
            a / b for a, b in zip(rate["on"], rate["off"], strict=True)),
        "ros_fraction_of_pingpong_best_over_best": on / ping,
        "ros_recorder_on_over_off_best_over_best": on / off,
        "ros_median_steps_per_s": {k: statistics.median(x["steps_per_s"] for x in v)
                                   for k, v in runs.items()},
        "ros_median_pingpong": statistics.median(pings),
        "ros_regrasp_steps": best_on["steps"],
        "ros_regrasp_call_wall_s": statistics.median(x["wall_call_s"] for x in runs["on"]),
        "ros_cpu_us_per_step_recorder_on": best_on["cpu_us_per_step"],
        "ros_cpu_us_per_step_recorder_off": max(
            runs["off"], key=lambda x: x["steps_per_s"])["cpu_us_per_step"],
    }


# --------------------------------------------------------------------------- 3. latency


def bench_latency(rounds: int, work: Path, recorder: str = "in_process",
                  control_dt: float | None = None) -> dict[str, Any]:
    """The node table's ``free_running`` profile (issue 14): the simulator in real time
    holding the last command, the controller answering the newest state behind the EKF.
    Per regrasp: its outcome, the state -> command latency (p50, p99) and the deadline
    misses: regrasp states answered a period late or more, or never (skipped)."""
    from rclpy.serialization import deserialize_message

    from swingup_interfaces.msg import GripperCommand, ObjectState

    progress("latency: starting the graph (recorder on), free-running")
    g = RosGraph("free", recorder, work, control_dt=control_dt, profiles=("free_running",))
    period = g.control_dt
    states: list[tuple[bytes, dict]] = []
    commands: list[tuple[bytes, dict]] = []
    # The observer: raw subscriptions (no deserialisation while it runs) on a node that no
    # executor spins, drained every 10 ms, so that watching costs a take per message and no
    # wake-up at all (an executor here costs ~0.7 ms of CPU per step, as much as a node).
    # The stamps are DDS's own: the state's source stamp (the simulator's publish) and the
    # command's reception stamp here (the same host's clock).
    observer = rclpy_node("bench_observer", g.ros.context)
    subs = [(observer.create_subscription(t, topic, lambda _m: None, _reliable(1000),
                                          raw=True), sink)
            for t, topic, sink in ((ObjectState, "/swingup/object_state", states),
                                   (GripperCommand, "/swingup/command", commands))]

    def drain() -> None:
        for sub, sink in subs:
            with sub.handle:
                while (taken := sub.handle.take_message(sub.msg_type, True)) is not None:
                    sink.append(taken)

    g.ros.pollers.append(drain)
    lat: list[float] = []
    pub_lat: list[float] = []
    outcomes: list[bool] = []
    misses: list[int] = []  # per regrasp: states answered late (>= a period) or never
    answered: list[int] = []
    cpu: dict[str, float] = {}
    try:
        g.regrasp()  # warm: discovery, the recorder's subscriptions
        for r in range(rounds):
            states.clear()
            commands.clear()
            res = g.regrasp()
            g.ros.spin_until(lambda: False, 0.2)  # the last messages in
            sent: dict[tuple[int, int], int] = {}
            for raw, info in states:
                m = deserialize_message(raw, ObjectState)
                sent.setdefault((m.episode, m.step), info["source_timestamp"])
            n0 = len(lat)
            steps: list[int] = []
            late = 0
            for raw, info in commands:
                c = deserialize_message(raw, GripperCommand)
                if c.phase in (GripperCommand.IDLE, GripperCommand.DONE,
                               GripperCommand.ABORTED):
                    continue  # only the regrasp's own steps
                t_state = sent.get((c.episode, c.step))
                if t_state is not None:
                    lat.append((info["received_timestamp"] - t_state) * 1e-6)
                    pub_lat.append((info["source_timestamp"] - t_state) * 1e-6)
                    late += lat[-1] >= period * 1e3
                    steps.append(c.step)
            skipped = max(steps) - min(steps) + 1 - len(set(steps)) if steps else 0
            misses.append(late + skipped)
            answered.append(len(steps))
            outcomes.append(res["success"])
            if res.get("cpu_us_per_step"):
                cpu = res["cpu_us_per_step"]
            verdict = "success" if res["success"] else f"FAILED ({res['message']})"
            progress(f"latency round {r + 1}/{rounds}: regrasp {verdict}, {len(lat) - n0} "
                     f"commands, p50 {_pct(lat[n0:], 50):.3f} ms, p99 "
                     f"{_pct(lat[n0:], 99):.3f} ms, {misses[-1]} deadline misses "
                     f"({skipped} states skipped)")
    finally:
        observer.destroy_node()
        g.stop()
    return {
        "latency_p50_ms": _pct(lat, 50),
        "latency_p99_ms": _pct(lat, 99),
        "latency_max_ms": max(lat) if lat else None,
        "latency_to_command_publish_p99_ms": _pct(pub_lat, 99),
        "latency_samples": len(lat),
        "latency_regrasps_succeeded": f"{sum(outcomes)}/{len(outcomes)}",
        "latency_successes": sum(outcomes),
        "latency_regrasps": len(outcomes),
        "latency_control_dt_s": period,
        "latency_deadline_misses_per_regrasp": misses,
        "latency_deadline_miss_share": sum(misses) / max(1, sum(answered) + sum(misses)),
        # CPU the graph's nodes need per 1 ms step (a full regrasp): over the cores' 1 ms
        # each (and what other users leave of them), free-running cannot keep real time.
        "latency_cpu_us_per_step": cpu,
    }


def python_loop_s() -> float:
    """The machine's quick CPU figure: a 5M-iteration empty Python loop, wall s."""
    t0 = time.perf_counter()
    for _ in range(5_000_000):
        pass
    return time.perf_counter() - t0


def _pct(values: list[float], q: float) -> float:
    if not values:
        return math.nan
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(q / 100 * len(ordered)) - 1))]


# --------------------------------------------------------------------------- report


def verdicts(figures: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for key, (op, limit) in GOALS.items():
        value = figures.get(key)
        if value is None or (isinstance(value, float) and math.isnan(value)):
            out[key] = {"goal": f"{op} {limit:g}", "value": None, "pass": None}
            continue
        ok = {"<=": value <= limit, ">=": value >= limit, "<": value < limit}[op]
        out[key] = {"goal": f"{op} {limit:g}", "value": value, "pass": bool(ok)}
    return out


TABLE = [
    ("plan_auto_pitch_median_ms", "plan a request, automatic pitch, median ms", "{:.0f}"),
    ("plan_auto_pitch_max_ms", "  max ms", "{:.0f}"),
    ("plan_pitch130_median_ms", "plan a request, pitch 130 deg, median ms", "{:.0f}"),
    ("plan_pitch130_max_ms", "  max ms", "{:.0f}"),
    ("lib_cpu_per_sim_s", "library regrasp, CPU s per sim s", "{:.3f}"),
    ("lib_ratio_to_bare_pinocchio", "  / bare Pinocchio calls (ABA, RNEA, J, Jdot)", "{:.2f}x"),
    ("ros_rtf_recorder_on", "ROS lockstep RTF, recorder on", "{:.2f}"),
    ("ros_rtf_recorder_off", "ROS lockstep RTF, recorder off", "{:.2f}"),
    ("ros_pingpong_round_trips_per_s", "rclpy ping-pong, round trips/s", "{:.0f}"),
    ("ros_fraction_of_pingpong", "  lockstep steps/s / ping-pong (recorder on)*", "{:.0%}"),
    ("ros_recorder_on_over_off", "  recorder on / off step rate*", "{:.0%}"),
    ("ros_rtf_recorder_dds", "ROS lockstep RTF, recorder over DDS", "{:.2f}"),
    ("ros_recorder_dds_over_off", "  recorder over DDS / off step rate*", "{:.0%}"),
    ("latency_p50_ms", "free-running state -> command p50, ms", "{:.3f}"),
    ("latency_p99_ms", "free-running state -> command p99, ms", "{:.3f}"),
    ("latency_successes", "free-running regrasps succeeded", "{:d}"),
    ("latency_deadline_miss_share", "  states answered late or never", "{:.1%}"),
    ("batch_regrasps_per_s", "batch regrasps/s, all cores", "{:.1f}"),
    ("batch_scaling_2_over_1", "  scaling 1 -> 2 processes", "{:.2f}x"),
    ("sweep_regrasps_per_s_pool", "sweep regrasps/s, process pool", "{:.2f}"),
    ("sweep_regrasps_per_s_dask_1", "sweep regrasps/s, Dask 1 worker", "{:.2f}"),
    ("sweep_regrasps_per_s_dask_2", "sweep regrasps/s, Dask 2 workers", "{:.2f}"),
    ("sweep_dask_2_over_pool", "  Dask 2 workers / process pool*", "{:.0%}"),
    ("sweep_pool_ms_per_empty_task", "  pool's own cost per task, ms", "{:.2f}"),
    ("sweep_dask_ms_per_empty_task", "  Dask's own cost per task, ms", "{:.2f}"),
    ("sweep_dask_overhead_share", "  Dask's extra cost / regrasp (pool)", "{:.1%}"),
]


def report(figures: dict[str, Any]) -> None:
    checks = figures["goals"]
    print("\nbench: results (best round; * median of the rounds' own ratios; goals: issues 7 "
          "and 12)")
    for key, label, fmt in TABLE:
        if key not in figures or figures[key] is None:
            continue
        verdict = ""
        if key in checks and checks[key]["pass"] is not None:
            verdict = f"  goal {checks[key]['goal']}: {'ok' if checks[key]['pass'] else 'MISSED'}"
        print(f"  {label:<48} {fmt.format(figures[key]):>9}{verdict}")
    for key, *_ in PLAN_CASES:
        if figures.get(f"plan_{key}_refused"):
            print(f"  plan {key}: REFUSED: {figures[f'plan_{key}_refused']}")
    print(f"  total wall time {figures['bench_wall_s']:.0f} s", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench", description=__doc__.split("\n")[0])
    p.add_argument("--json", action="store_true", help="last line: one JSON object")
    p.add_argument("--rounds", type=int, default=7, help="interleaved rounds per figure")
    p.add_argument("--only", default="plan,lib,ros,latency,batch,sweep",
                   help="comma-separated sections (plan, lib, ros, latency, batch, sweep)")
    p.add_argument("--recorder", choices=("in_process", "dds"), default="in_process",
                   help="how the recording graphs record: the simulator hosts the recorder "
                        "(in_process, then a DDS recorder's graph runs alongside in 'ros') "
                        "or the stand-alone bag_recorder (dds)")
    p.add_argument("--control-dt", type=float, metavar="S",
                   help="control period of the ros and latency graphs, s (0.002: 500 Hz, "
                        "0.008: 125 Hz; default the shipped one)")
    p.add_argument("--free-rounds", type=int, default=20,
                   help="free-running regrasps in 'latency' (default 20)")
    p.add_argument("--echo", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.echo:
        return echo_main()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    sections = set(args.only.split(","))
    t0 = time.monotonic()
    work = Path(tempfile.mkdtemp(prefix="swingup-bench-"))
    figures: dict[str, Any] = {"machine_cores": os.cpu_count(),
                               "machine_python_loop_s": python_loop_s(),
                               "load_average_at_start": os.getloadavg()[0]}
    errors: dict[str, str] = {}
    steps = [("plan", lambda: bench_plan(args.rounds)),
             ("lib", lambda: bench_library(args.rounds)),
             ("batch", lambda: bench_batch(args.rounds, 8 * (os.cpu_count() or 1))),
             ("sweep", lambda: bench_sweep(args.rounds)),
             ("ros", lambda: bench_ros(args.rounds, work, args.recorder, args.control_dt)),
             ("latency", lambda: bench_latency(args.free_rounds, work, args.recorder,
                                               args.control_dt))]
    try:
        for name, fn in steps:
            if name not in sections:
                continue
            progress(f"--- {name} ---")
            try:
                figures.update(fn())
            except Exception as exc:  # report the others; this one fails its goals
                errors[name] = f"{type(exc).__name__}: {exc}"
                progress(f"{name} failed: {errors[name]} (logs in {work})")
    except KeyboardInterrupt:
        errors["interrupted"] = "Ctrl-C"
    finally:
        if not errors:
            shutil.rmtree(work, ignore_errors=True)
    figures["bench_wall_s"] = time.monotonic() - t0
    figures["load_average_at_end"] = os.getloadavg()[0]
    figures["goals"] = verdicts(figures)
    figures["errors"] = errors
    report(figures)
    if args.json:
        print(json.dumps(_jsonable(figures)))
    if errors:
        return 2
    return 0 if all(v["pass"] for v in figures["goals"].values()) else 1


def _jsonable(value: Any) -> Any:
    """Strict JSON: NaN and infinities become null."""
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


if __name__ == "__main__":
    sys.exit(main())
