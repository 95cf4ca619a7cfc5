"""Running the trials: local worker processes or a Ray cluster, resume, hard time limits.

- Local: `workers` processes started with multiprocessing's 'spawn' method (a fresh interpreter,
  safe with MuJoCo and its GL back-end), one pipe each. Each worker keeps a `TrialContext`
  (scenes, databases, planners built once per object and variant) and is given the next trial
  of the object it last ran when there is one.
- Ray (`ray_address`): the same worker code in Ray actors, one CPU each (`pregrasp[ray]`).
- Every trial has a hard wall-clock limit enforced here: a worker that passes it is killed and
  replaced, and the trial is recorded as a `timeout` failure; a worker that dies is a `crash`;
  a trial function that raises is an `error`. The run always goes on.
- Results stream to the JSONL file as each trial ends (`ResultsWriter`); with `resume`, trials
  already in the file (same key and settings) are not run again.

Trials are deterministic given their spec, so the records do not depend on the runner or the
worker (except `trial.RUN_DEPENDENT_FIELDS`).
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
import socket
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

from pregrasp.bench.progress import Progress
from pregrasp.bench.results_file import ResultsFileError, ResultsWriter, read_results
from pregrasp.bench.trials import TrialSpec, error_record, record_key, run_trial
from pregrasp.errors import PregraspInputError

POLL_S = 0.2
_SINGLE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class RayUnavailableError(PregraspInputError):
    """--ray was given but Ray is not installed (or the cluster cannot be reached)."""


def default_trial_timeout(spec: TrialSpec) -> float:
    """The runner's hard limit for one trial: twice the planner's budget (it may overrun by one
    search), plus two minutes for building the scene and executing the plan in physics."""
    return 2.0 * spec.budget_s + 120.0


def function_name(fn: Callable[..., Any]) -> str:
    """'module:qualname' of a module-level function, the way workers import it."""
    name = f"{fn.__module__}:{fn.__qualname__}"
    if "<" in fn.__qualname__ or fn.__module__ == "__main__":
        raise ValueError(f"trial function {name} must be a module-level function of an importable module")
    return name


def _import_function(name: str) -> Callable[..., Any]:
    module, _, qualname = name.partition(":")
    target: Any = importlib.import_module(module)
    for part in qualname.split("."):
        target = getattr(target, part)
    return target


class WorkerCore:
    """What a worker does with one trial spec: run the trial function, catch what it raises,
    and return a JSON-able record (used by local worker processes and Ray actors)."""

    def __init__(self, trial_fn_name: str, runner: str):
        os.environ.setdefault("MUJOCO_GL", "egl")
        from pregrasp.bench.trials import TrialContext

        self.fn = _import_function(trial_fn_name)
        self.context = TrialContext()
        self.worker = f"{runner}:{socket.gethostname()}:{os.getpid()}"

    def run(self, spec_dict: dict[str, Any]) -> dict[str, Any]:
        import json

        spec = TrialSpec.from_dict(spec_dict)
        t0 = time.perf_counter()
        try:
            record = self.fn(spec, self.context)
            json.dumps(record, allow_nan=False)  # a record must be writable as one JSON line
        except Exception as error:  # noqa: BLE001 - any failure of a trial is that trial's result
            frame = traceback.extract_tb(error.__traceback__)[-1] if error.__traceback__ else None
            where = f" (at {Path(frame.filename).name}:{frame.lineno})" if frame else ""
            record = error_record(spec, "error", f"{type(error).__name__}: {error}{where}", time.perf_counter() - t0)
        record["run"] = {"worker": self.worker}
        return record


def single_threaded_numerics() -> None:
    """One thread for the BLAS and OpenMP pools of this process, for the rest of its life: a
    worker shares the cores with the others, and the planner's small products (a 864 x 5 by
    5 x 144 matrix, `_line_intervals`) lose more to two threads fighting over a busy core than
    they gain. The environment variables alone do not do it: a spawned worker imports the
    parent's main module (`pregrasp.cli`, and numpy with it) before its target runs, so the
    pools exist by then; `threadpoolctl` resizes the loaded ones, the variables cover those
    loaded later. (Before this, with 2 workers, the CD's failing direct search took 2.2x its
    single-threaded time, and the trial beside it slowed too.)"""
    from threadpoolctl import threadpool_limits

    for var in _SINGLE_THREAD:
        os.environ[var] = "1"
    threadpool_limits(limits=1)


def _worker_main(conn: Connection, trial_fn_name: str, single_thread: bool) -> None:
    """A local worker process: receive specs, send records, until told to stop (None) or EOF."""
    if single_thread:
        single_threaded_numerics()
    core = WorkerCore(trial_fn_name, "local")
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            break
        if message is None:
            break
        try:
            conn.send(core.run(message))
        except (BrokenPipeError, OSError):  # the parent is gone
            break


@dataclass
class _Slot:
    process: Any
    conn: Connection
    last_object: str | None = None
    spec: TrialSpec | None = None
    started: float = 0.0


def _next_spec(pending: deque[TrialSpec], last_object: str | None) -> TrialSpec:
    """The next trial of the worker's last object, else the first pending one (scene reuse)."""
    if last_object is not None:
        for i, spec in enumerate(pending):
            if spec.object == last_object:
                del pending[i]
                return spec
    return pending.popleft()


class LocalRunner:
    """`workers` spawned processes; a hung or dead worker is killed and replaced."""

    def __init__(self, workers: int, trial_fn: Callable[..., Any] = run_trial, timeout: Callable[[TrialSpec], float] = default_trial_timeout):
        self.workers = max(1, int(workers))
        self.trial_fn_name = function_name(trial_fn)
        self.timeout = timeout
        self._ctx = multiprocessing.get_context("spawn")

    def _start(self) -> _Slot:
        parent, child = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(target=_worker_main, args=(child, self.trial_fn_name, self.workers > 1), daemon=True)
        process.start()
        child.close()
        return _Slot(process, parent)

    @staticmethod
    def _stop(slot: _Slot, kill: bool = False) -> None:
        if not kill:
            try:
                slot.conn.send(None)
            except (OSError, BrokenPipeError):
                pass
            slot.process.join(timeout=5)
        if slot.process.is_alive():
            slot.process.kill()
            slot.process.join(timeout=5)
        slot.conn.close()

    def run(self, specs: Sequence[TrialSpec], on_record: Callable[[dict[str, Any]], None]) -> None:
        pending = deque(specs)
        slots = [self._start() for _ in range(min(self.workers, len(pending)))]
        try:
            while pending or any(s.spec is not None for s in slots):
                for i, slot in enumerate(slots):
                    if slot.spec is None and pending:
                        spec = _next_spec(pending, slot.last_object)
                        try:
                            slot.conn.send(spec.to_dict())
                        except (BrokenPipeError, OSError):  # the idle worker died: replace it and send again
                            self._stop(slot, kill=True)
                            slots[i] = slot = self._start()
                            slot.conn.send(spec.to_dict())
                        slot.spec, slot.last_object, slot.started = spec, spec.object, time.perf_counter()
                busy = [s for s in slots if s.spec is not None]
                ready = wait([s.conn for s in busy], timeout=POLL_S)
                for i, slot in enumerate(slots):
                    if slot.spec is None:
                        continue
                    elapsed = time.perf_counter() - slot.started
                    record = None
                    if slot.conn in ready:
                        try:
                            record = slot.conn.recv()
                        except (EOFError, OSError):
                            slot.process.join(timeout=5)
                            record = error_record(slot.spec, "crash", f"worker process died (exit code {slot.process.exitcode})", elapsed)
                            self._stop(slot, kill=True)
                            slots[i] = slot = self._start()
                    elif elapsed > self.timeout(slot.spec):
                        limit = self.timeout(slot.spec)
                        self._stop(slot, kill=True)
                        record = error_record(slot.spec, "timeout", f"trial passed its hard time limit of {limit:.0f} s; worker killed", elapsed)
                        slots[i] = slot = self._start()
                    if record is not None:
                        record.setdefault("run", {})["runner"] = "local"
                        slot.spec = None
                        on_record(record)
        finally:
            for slot in slots:
                self._stop(slot, kill=slot.spec is not None)


class _RayWorker:
    """A Ray actor around `WorkerCore` (one CPU, its own TrialContext, one numerics thread)."""

    def __init__(self, trial_fn_name: str):
        single_threaded_numerics()
        self.core = WorkerCore(trial_fn_name, "ray")

    def run(self, spec_dict: dict[str, Any]) -> dict[str, Any]:
        return self.core.run(spec_dict)


def import_ray():
    try:
        import ray
    except ImportError:
        raise RayUnavailableError("--ray needs Ray, which is not installed: pip install 'pregrasp[ray]' (or run without --ray)") from None
    return ray


class RayRunner:
    """The same trials on a Ray cluster: `address` as for `ray.init` ('auto', 'ray://host:10001'),
    or 'local' to start a private local instance. An already initialised Ray is used as it is."""

    def __init__(self, address: str, workers: int | None = None, trial_fn: Callable[..., Any] = run_trial,
                 timeout: Callable[[TrialSpec], float] = default_trial_timeout):
        self.ray = import_ray()
        self.address = address
        self.workers = workers
        self.trial_fn_name = function_name(trial_fn)
        self.timeout = timeout
        self._owns = False

    def _init(self) -> None:
        ray = self.ray
        if ray.is_initialized():
            return
        try:
            if self.address == "local":
                ray.init(address="local", num_cpus=self.workers, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=self.address, log_to_driver=False,
                         runtime_env={"env_vars": {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), **{v: "1" for v in _SINGLE_THREAD}}})
        except (ConnectionError, ValueError, RuntimeError) as error:
            raise RayUnavailableError(f"--ray {self.address}: cannot connect to the Ray cluster ({str(error).splitlines()[0]})") from None
        self._owns = True

    def run(self, specs: Sequence[TrialSpec], on_record: Callable[[dict[str, Any]], None]) -> None:
        ray = self.ray
        self._init()
        try:
            cpus = int(ray.cluster_resources().get("CPU", 1))
            count = max(1, min(self.workers or cpus, len(specs)))
            actor_class = ray.remote(num_cpus=1, max_restarts=0)(_RayWorker)
            actors = [actor_class.remote(self.trial_fn_name) for _ in range(count)]
            last: dict[int, str | None] = {i: None for i in range(count)}
            pending = deque(specs)
            running: dict[Any, tuple[int, TrialSpec, float]] = {}

            def dispatch(i: int) -> None:
                spec = _next_spec(pending, last[i])
                last[i] = spec.object
                running[actors[i].run.remote(spec.to_dict())] = (i, spec, time.perf_counter())

            for i in range(count):
                if pending:
                    dispatch(i)
            while running:
                ready, _ = ray.wait(list(running), num_returns=1, timeout=POLL_S)
                now = time.perf_counter()
                finished = []
                for ref in ready:
                    i, spec, t0 = running.pop(ref)
                    try:
                        record = ray.get(ref)
                    except ray.exceptions.RayActorError as error:
                        record = error_record(spec, "crash", f"Ray worker died ({type(error).__name__})", now - t0)
                        actors[i] = actor_class.remote(self.trial_fn_name)
                    except ray.exceptions.RayError as error:
                        record = error_record(spec, "error", f"{type(error).__name__}: {str(error).splitlines()[0]}", now - t0)
                    finished.append((i, record))
                for ref, (i, spec, t0) in list(running.items()):
                    if now - t0 > self.timeout(spec):
                        running.pop(ref)
                        ray.kill(actors[i], no_restart=True)
                        actors[i] = actor_class.remote(self.trial_fn_name)
                        finished.append((i, error_record(spec, "timeout", f"trial passed its hard time limit of {self.timeout(spec):.0f} s; "
                                                         "worker killed", now - t0)))
                for i, record in finished:
                    record.setdefault("run", {})["runner"] = "ray"
                    on_record(record)
                    if pending:
                        dispatch(i)
            for actor in actors:
                ray.kill(actor, no_restart=True)
        finally:
            if self._owns:
                ray.shutdown()


@dataclass(frozen=True)
class RunOutcome:
    records: list[dict[str, Any]]  # one per spec, in spec order
    reused: int  # finished trials found in the file (resume)
    ran: int  # trials run now
    ignored: int  # records in the file that are not trials of this protocol


def _check_reusable(record: dict[str, Any], spec: TrialSpec, path: Path) -> None:
    where = f"{path}: trial {spec.object} pose {spec.pose_index} ({spec.variant}/{spec.strategy}, seed {spec.seed})"
    if record.get("settings") != spec.settings():
        raise ResultsFileError(f"{where} was run with settings {record.get('settings')}, this run uses {spec.settings()}; "
                               "use another --out, or the same settings")
    pose = record.get("pose") or {}
    if any(abs(float(pose.get(k, float("nan"))) - v) > 1e-9 for k, v in zip(("x", "y", "yaw"), spec.pose)) or not pose:
        raise ResultsFileError(f"{where} has another pose than this version samples; use another --out")


def run_bench(specs: Sequence[TrialSpec], out: str | Path, *, resume: bool, runner: LocalRunner | RayRunner,
              progress: Progress | None = None) -> RunOutcome:
    """Run every spec not already finished in `out` (with `resume`), appending each record as it
    ends; return the records of all specs."""
    path = Path(out)
    existing = read_results(path) if resume else None
    finished: dict[tuple, dict[str, Any]] = {}
    if existing is not None:
        for record in existing.records:
            try:
                finished[record_key(record)] = record
            except (KeyError, TypeError, ValueError):
                raise ResultsFileError(f"{path}: a line is not a pregrasp bench trial record (no variant/strategy/object/pose_index/seed)") from None
    wanted = {spec.key: spec for spec in specs}
    for key, spec in wanted.items():
        if key in finished:
            _check_reusable(finished[key], spec, path)
    todo = [spec for spec in specs if spec.key not in finished]
    results: dict[tuple, dict[str, Any]] = {k: r for k, r in finished.items() if k in wanted}
    if progress is not None:
        progress.start(len(specs), list(results.values()))
    with ResultsWriter(path, fresh=existing is None, valid_bytes=existing.valid_bytes if existing else 0) as writer:
        def on_record(record: dict[str, Any]) -> None:
            writer.append(record)
            results[record_key(record)] = record
            if progress is not None:
                progress.update(record)

        if todo:
            runner.run(todo, on_record)
    if progress is not None:
        progress.finish()
    missing = [k for k in wanted if k not in results]
    if missing:  # cannot happen unless a trial function returns a record for another trial
        raise RuntimeError(f"{len(missing)} trials have no record, e.g. {missing[0]}")
    return RunOutcome([results[spec.key] for spec in specs], len(specs) - len(todo), len(todo),
                      sum(1 for k in finished if k not in wanted))


def cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1

