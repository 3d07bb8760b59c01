"""Where the studies' regrasps run: in this process, a process pool, or Dask distributed.

``scripts/sweep`` and ``scripts/robustness`` map one pure function over a list of tasks
(one headless regrasp each) with :func:`run_map`, chosen by their command line
(:func:`add_arguments`):

- ``--scheduler ADDRESS``: a running Dask cluster (``dask scheduler`` + ``dask worker``, or
  any deployment: SSH, Kubernetes, Slurm through dask-jobqueue);
- else, ``--jobs N`` with N > 1: a ``LocalCluster`` of N worker processes with one thread
  each, on loopback only (no dashboard);
- ``--jobs 1``: in this process (no Dask, no pool);
- ``--executor processes``: the standard library's process pool (:func:`parallel_map`,
  the reference the bench compares Dask against).

The result does not depend on where a task ran: each task carries everything it needs
(the robustness study's noise seed is the task's, not the worker's), results are stored by
the task's index, and the scripts sort their rows. A worker whose process dies has its
tasks rerun on the others by the scheduler (each future completes once, so nothing is
counted twice). Bad input ends the study with one line and exit status 1, never a hang: an
unreachable scheduler, a scheduler without workers, a worker that runs another version of
the project (:func:`project_version`, both named) and a task that raises.

Ctrl-C (SIGINT) stops the map at once and returns what is done (see :func:`parallel_map`
for why no KeyboardInterrupt is raised in the main thread); the scripts then write their
partial outputs and exit 130. The progress line is tqdm's.

What a worker needs: the pure packages (``swingup_core``, ``swingup_sim``,
``swingup_controller``, ``swingup_studies``) and their shipped ``config/`` (or
``$SWINGUP_CONFIG_DIR``), with this repository's ``requirements.txt``; the headless path
imports no rclpy (test_import_rules).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import hashlib
import importlib
import math
import multiprocessing
import os
import queue
import signal
import sys
import threading
import time
import uuid
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

#: The packages a task runs: their sources (and shipped parameter files) make the version.
PACKAGES = ("swingup_core", "swingup_sim", "swingup_controller", "swingup_studies")
#: (package, parameter file) the pure library reads its defaults from.
CONFIG_FILES = (("swingup_core", "bar.yaml"), ("swingup_sim", "sim.yaml"),
                ("swingup_sim", "imperfections.yaml"),
                ("swingup_controller", "controller.yaml"))
#: Seconds to reach a scheduler, and to wait for its first worker.
CONNECT_TIMEOUT_S = 10.0
WORKER_TIMEOUT_S = 60.0
#: A study whose cluster has had no worker for this long stops (instead of waiting forever).
NO_WORKER_TIMEOUT_S = 60.0


class StudyError(SystemExit):
    """The study cannot go on: one line on stderr, exit status 1 (a SystemExit with text)."""


# ---------------------------------------------------------------------- version


@functools.cache
def project_version() -> str:
    """``swingup <digest> (pinocchio X, numpy Y)``: the digest covers the
    sources of :data:`PACKAGES` as this process imports them and the parameter files they
    read, so two processes with the same string compute the same rows."""
    import numpy
    import pinocchio

    from swingup_core import params

    digest = hashlib.sha256()
    for name in PACKAGES:
        root = Path(importlib.import_module(name).__file__).resolve().parent
        for path in sorted(root.rglob("*.py")):
            digest.update(f"{name}/{path.relative_to(root).as_posix()}\0".encode())
            digest.update(path.read_bytes())
    for package, file in CONFIG_FILES:
        importlib.import_module(package)
        digest.update(f"config/{file}\0".encode())
        digest.update((params.config_dir(package, file) / file).read_bytes())
    # No release number: a worker may import the packages from a checkout's src/ (no
    # installed metadata), and the digest is what says that two trees compute alike.
    return (f"swingup {digest.hexdigest()[:12]} (pinocchio {pinocchio.__version__}, "
            f"numpy {numpy.__version__})")


def run_checked(fn: Callable[[Any], dict], task: Any, version: str) -> dict:
    """On a worker: ``fn(task)``, refused if this worker's project is not ``version``."""
    mine = project_version()
    if mine != version:
        raise RuntimeError(f"this worker runs {mine}, the client {version}")
    return fn(task)


# ---------------------------------------------------------------------- progress


class _Lines:
    """A stream for tqdm off a terminal: each redraw as a line of its own (a log or a pipe
    gets lines, not carriage returns), a repeated line once."""

    def __init__(self, stream) -> None:
        self.stream, self._last = stream, ""

    def write(self, text: str) -> None:
        line = text.strip("\r\n").rstrip()
        if line and line != self._last:
            self._last = line
            self.stream.write(line + "\n")

    def flush(self) -> None:
        self.stream.flush()


class Progress:
    """The progress line on stderr (tqdm: redrawn in place on a terminal, else a line every
    10 %): done/total, percentage, the outcomes' counts, rate, elapsed and ETA."""

    def __init__(self, total: int, label: str, stream=None, width: int = 28) -> None:
        from tqdm import tqdm

        stream = sys.stderr if stream is None else stream
        self.total, self.label, self.stream = total, label, stream
        self.done = 0
        self.counts: Counter[str] = Counter()
        self.start = time.monotonic()
        tty = hasattr(stream, "isatty") and stream.isatty()
        every = {} if tty else {"miniters": max(1, math.ceil(total / 10)), "mininterval": 0.0,
                                "maxinterval": math.inf}
        self._bar = tqdm(
            total=total, desc=label, file=stream if tty else _Lines(stream), ascii="-#",
            unit=" regrasps", dynamic_ncols=tty, leave=True, delay=1e-9, postfix=self._counts(),
            bar_format=f"{{desc}} [{{bar:{width}}}] {{n_fmt}}/{{total_fmt}} "
            "{percentage:3.0f}%{postfix}  {rate_noinv_fmt}  elapsed {elapsed}  eta {remaining}",
            **every)

    def _counts(self) -> str:
        return " ".join(f"{k} {self.counts[k]}" for k in ("success", "rejected", "failed")
                        if k in self.counts or k == "success")

    def update(self, outcome: str) -> None:
        self.done += 1
        self.counts[outcome] += 1
        self._bar.set_postfix_str(self._counts(), refresh=False)
        self._bar.update(1)

    def line(self) -> str:
        return str(self._bar)

    def close(self) -> None:
        self._bar.close()


# ---------------------------------------------------------------------- executors


def add_arguments(parser: argparse.ArgumentParser, jobs: int) -> None:
    """``--jobs``, ``--scheduler`` and ``--executor`` (see the module's doc)."""
    parser.add_argument("--jobs", type=int, default=jobs,
                        help="worker processes on this machine (default: all cores; 1: in "
                        "this process); ignored with --scheduler")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: a "
                        "LocalCluster of --jobs workers on loopback)")
    parser.add_argument("--executor", choices=("auto", "dask", "processes", "inprocess"),
                        default="auto", help="auto (default): Dask, or this process for "
                        "--jobs 1 without --scheduler; dask: Dask even for --jobs 1; "
                        "processes: the standard library's process pool")


def check_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")
    if args.scheduler and args.executor in ("processes", "inprocess"):
        parser.error(f"--scheduler runs on Dask, not --executor {args.executor}")


def describe(args: argparse.Namespace) -> str:
    """Where the tasks run, for the scripts' first line."""
    executor = _executor(args)
    if executor == "dask":
        return (f"on the Dask cluster at {args.scheduler}" if args.scheduler
                else f"on a local Dask cluster of {args.jobs} workers")
    if executor == "processes":
        return f"in a pool of {args.jobs} processes"
    return "in this process"


def _executor(args: argparse.Namespace) -> str:
    if args.scheduler:
        return "dask"
    if args.executor == "auto":
        return "inprocess" if args.jobs <= 1 else "dask"
    return args.executor


def run_map(fn: Callable[[Any], dict], tasks: Sequence[Any], args: argparse.Namespace,
            progress: Progress) -> tuple[list[dict | None], bool]:
    """``fn`` over ``tasks`` where ``args`` (:func:`add_arguments`) say; ``(results in task
    order, interrupted)``. A failure (see the module's doc) raises :class:`StudyError`."""
    executor = _executor(args)
    if executor == "dask":
        return dask_map(fn, tasks, progress, jobs=args.jobs, scheduler=args.scheduler)
    return parallel_map(fn, tasks, 1 if executor == "inprocess" else args.jobs, progress)


def _failed(label: str, task: Any, exc: BaseException) -> StudyError:
    text = str(exc).strip().splitlines()
    first = text[0] if text else ""
    return StudyError(f"{label}: task {task!r} failed: {type(exc).__name__}: {first}")


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C is the parent's to handle (it stops the workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


#: Put on the results queue by the SIGINT handler.
_STOP = object()


def parallel_map(fn: Callable[[Any], dict], tasks: Sequence[Any], jobs: int,
                 progress: Progress) -> tuple[list[dict | None], bool]:
    """``fn`` over ``tasks`` in ``jobs`` processes (``jobs`` 1: in this process);
    ``(results in task order, interrupted)``.

    Each result must be a dict with an ``outcome`` (counted on the progress line). On Ctrl-C
    (SIGINT) the queued tasks are cancelled, the workers stopped at once (the tasks they were
    on are dropped) and the results so far returned (None for the rest). A task that raises
    stops the map with :class:`StudyError`.

    Why no KeyboardInterrupt here: raised at an arbitrary point of the main thread, it can
    leave a future's lock held (``concurrent.futures.wait`` takes every pending future's
    condition in a loop), and the executor's manager thread then blocks forever on it,
    so the sweep and its workers never exit (issue 18). The handler below only puts a
    marker on a ``queue.SimpleQueue`` (reentrant, safe in a signal handler), which the
    loop reads beside the results the futures' callbacks put there.
    """
    results: list[dict | None] = [None] * len(tasks)
    if jobs <= 1:
        try:
            for i, task in enumerate(tasks):
                try:
                    results[i] = fn(task)
                except Exception as exc:
                    raise _failed(progress.label, task, exc) from exc
                progress.update(results[i]["outcome"])
        except KeyboardInterrupt:
            return results, True
        return results, False
    finished: queue.SimpleQueue = queue.SimpleQueue()
    previous = signal.signal(signal.SIGINT, lambda _sig, _frame: finished.put(_STOP))
    before = set(multiprocessing.active_children())
    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_ignore_sigint)
    futures = []
    interrupted = True  # until every result is in (an exception also stops the workers)
    try:
        for i, task in enumerate(tasks):
            fut = pool.submit(fn, task)
            fut.add_done_callback(lambda f, i=i: finished.put((i, f)))
            futures.append(fut)
        left = len(tasks)
        while left:
            item = finished.get()
            if item is _STOP:
                break
            i, fut = item
            left -= 1
            try:
                results[i] = fut.result()
            except Exception as exc:
                raise _failed(progress.label, tasks[i], exc) from exc
            progress.update(results[i]["outcome"])
        interrupted = left > 0
    finally:
        if interrupted:
            for fut in futures:
                fut.cancel()
            for child in set(multiprocessing.active_children()) - before:
                child.terminate()  # the pool's workers: the manager thread then winds up
        pool.shutdown(wait=True)
        signal.signal(signal.SIGINT, previous)
    return results, interrupted


@functools.cache
def ignore_sigint_plugin() -> type:
    """The Dask worker plugin of the LocalCluster (a class made on first use: importing
    distributed costs a study that runs in this process): Ctrl-C in a terminal reaches
    the whole process group, and it is the client's to handle (it stops the study, then
    the cluster); a worker that took it would die with a traceback instead."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreSigint(WorkerPlugin):
        name = "swingup-ignore-sigint"

        def setup(self, worker) -> None:
            with contextlib.suppress(ValueError):  # not the process's main thread
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    return IgnoreSigint


def local_cluster(jobs: int):
    """A Dask LocalCluster of ``jobs`` worker processes, one thread each, on loopback only,
    without dashboards, quiet; and its Client."""
    import logging

    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None,
                           worker_dashboard_address=None, silence_logs=logging.ERROR,
                           # its HTTP routes (health, metrics) on a free loopback port
                           scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
    client = Client(cluster, set_as_default=False)
    client.register_plugin(ignore_sigint_plugin()())  # also on a restarted worker
    return client, cluster


def connect(address: str, label: str):
    """A Client of the scheduler at ``address``, with at least one worker; StudyError
    (one line) when it cannot be reached in CONNECT_TIMEOUT_S or has no worker."""
    from distributed import Client

    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except Exception as exc:
        raise StudyError(f"{label}: cannot reach the Dask scheduler at {address} "
                         f"({type(exc).__name__}: {str(exc).strip() or 'no answer'})") from None
    try:
        client.wait_for_workers(1, timeout=WORKER_TIMEOUT_S)
    except Exception:
        client.close()
        raise StudyError(f"{label}: the Dask scheduler at {address} has no worker "
                         f"(waited {WORKER_TIMEOUT_S:g} s)") from None
    return client


def check_versions(client, label: str) -> str:
    """The client's :func:`project_version`, after checking every worker's: StudyError
    naming both when one differs (or cannot run this project's check at all)."""
    mine = project_version()
    try:
        theirs = client.run(project_version)
    except Exception as exc:
        raise StudyError(f"{label}: the workers cannot run this project's version check "
                         f"({type(exc).__name__}: {exc}); this client runs {mine}") from None
    for worker, version in sorted(theirs.items()):
        if version != mine:
            raise StudyError(f"{label}: worker {worker} runs {version}, this client runs "
                             f"{mine}: install the same project on every worker")
    return mine


def dask_map(fn: Callable[[Any], dict], tasks: Sequence[Any], progress: Progress, *,
             jobs: int = 1, scheduler: str | None = None,
             client=None) -> tuple[list[dict | None], bool]:
    """``fn`` over ``tasks`` as Dask tasks; ``(results in task order, interrupted)``.

    On ``client`` if given (left open), else on the scheduler at ``scheduler``, else on a
    LocalCluster of ``jobs`` workers (both closed at the end). Ctrl-C as in
    :func:`parallel_map`: the handler only puts a marker on the queue that a collector
    thread (``as_completed``, results fetched in batches) fills; the pending tasks are then
    cancelled.
    """
    from distributed import as_completed

    label = progress.label
    own = client is None
    cluster = None
    finished: queue.SimpleQueue = queue.SimpleQueue()
    previous = signal.signal(signal.SIGINT, lambda _sig, _frame: finished.put(_STOP))
    results: list[dict | None] = [None] * len(tasks)
    interrupted = True
    futures: list = []
    try:
        if own:
            client, cluster = ((connect(scheduler, label), None) if scheduler
                               else local_cluster(jobs))
        if not finished.empty():  # Ctrl-C while the cluster started
            return results, True
        version = check_versions(client, label)
        run = f"{label}-{uuid.uuid4().hex[:8]}"
        futures = client.map(run_checked, [fn] * len(tasks), tasks, [version] * len(tasks),
                             key=[f"{run}-{i}" for i in range(len(tasks))], pure=False)
        index = {f.key: i for i, f in enumerate(futures)}

        def collect() -> None:
            try:
                for fut, value in as_completed(futures, loop=client.loop, with_results=True,
                                               raise_errors=False):
                    finished.put((index[fut.key], fut, value))
            except Exception as exc:  # the connection lost: say so in the main thread
                finished.put((None, None, exc))

        threading.Thread(target=collect, name=f"{label}-results", daemon=True).start()
        left = len(tasks)
        idle_since = None
        while left:
            try:
                item = finished.get(timeout=1.0)
            except queue.Empty:
                idle_since = _watch_workers(client, label, idle_since)
                continue
            if item is _STOP:
                break
            i, fut, value = item
            if i is None:
                raise StudyError(f"{label}: lost the Dask cluster ({type(value).__name__}: "
                                 f"{value})")
            if fut.status != "finished":  # (the value is then an exc_info tuple)
                raise _failed(label, tasks[i], fut.exception(timeout=10))
            left -= 1
            results[i] = value
            progress.update(value["outcome"])
        interrupted = left > 0
    finally:
        if futures and interrupted:
            with contextlib.suppress(Exception):  # already going
                client.cancel(futures)
        if own and client is not None:
            with contextlib.suppress(Exception):  # already going
                client.close(timeout=10)
            if cluster is not None:
                with contextlib.suppress(Exception):  # already going
                    cluster.close(timeout=10)
        signal.signal(signal.SIGINT, previous)
    return results, interrupted


def _watch_workers(client, label: str, idle_since: float | None) -> float | None:
    """While no result comes: StudyError once the cluster has had no worker for
    NO_WORKER_TIMEOUT_S (a study never waits forever for workers that are gone)."""
    try:
        workers = len(client.nthreads())
    except Exception as exc:
        raise StudyError(f"{label}: lost the Dask scheduler ({type(exc).__name__}: {exc})"
                         ) from None
    if workers:
        return None
    now = time.monotonic()
    if idle_since is None:
        return now
    if now - idle_since > NO_WORKER_TIMEOUT_S:
        raise StudyError(f"{label}: the Dask cluster has had no worker for "
                         f"{NO_WORKER_TIMEOUT_S:g} s")
    return idle_since


def default_jobs() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
        os.cpu_count() or 1)
