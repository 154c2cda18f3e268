"""Run a scenario: every variant from every start with every seed, in-process or in parallel.

The unit of work is a *task*: one variant and a chunk of its episodes, run as
one batch (:func:`pf_gym.bench.episodes.run_batch`). With ``workers=1`` the
tasks run in this process; with ``workers=K`` in a pool of ``K`` processes;
with ``backend="ray"`` as Ray tasks (``pip install 'pf_gym[ray]'``; a local
instance, or a cluster at ``address``). Tasks are plain data (the scenario's
resolved dict), so each runs the same everywhere. A task that raises records
all its episodes as errors (with their seeds); the other tasks complete.

Before the first episode every controller and every episode's start are
checked (:mod:`pf_gym.bench.preflight`) and the kernels compiled in this
process, so that forked workers inherit them. Pool workers die with this
process; on a stop (Ctrl-C, or SIGTERM / SIGHUP under
:func:`pf_gym.bench.signals.handle_stops`) the queued tasks are cancelled, the
running ones return their episodes (the unfinished ones as ``"interrupted"``)
within :data:`STOP_GRACE` seconds, and the workers are killed.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing as mp
import os
import queue as _queue
import signal
import sys
import time
from dataclasses import dataclass, field

from pf_gym._validate import integer
from pf_gym.bench import controllers as CT
from pf_gym.bench import signals
from pf_gym.bench.episodes import Interrupted, error_rows, format_exception, run_batch
from pf_gym.bench.preflight import check_starts, kernels_cached, warm_up
from pf_gym.bench.scenarios import Scenario, from_dict

BACKENDS = ("process", "ray")


@dataclass
class RunResult:
    """Rows (one per episode, in scenario order), trajectories by row index, and run facts."""

    scenario: Scenario
    rows: list
    trajectories: dict = field(default_factory=dict)
    interrupted: bool = False
    wall_time: float = 0.0
    workers: int = 1
    backend: str = "process"
    #: per variant, the provenance of its controller (:func:`pf_gym.bench.controllers.describe`)
    controllers: dict = field(default_factory=dict)

    def errors(self) -> list:
        """The rows of episodes that raised (status ``"error"``): a controller, a start or a disturbance failed."""
        return [r for r in self.rows if r.get("status") == "error"]

    def by_variant(self) -> dict:
        out: dict = {}
        for r in self.rows:
            out.setdefault(r["variant"], []).append(r)
        return out


#: the largest number of episodes run as one batch
MAX_BATCH = 1024


def plan(scenario: Scenario, workers: int = 1, chunks: int | None = None) -> list[dict]:
    """The tasks of a scenario: ``{"variant", "episodes": [(index, start, seed), ...]}``, costliest first.

    With several workers and fewer variants than ``2 · workers``, each variant's
    episodes are split into chunks so that all workers have work; no chunk holds
    more than :data:`MAX_BATCH` episodes, so that a Ctrl-C keeps the chunks
    already finished (the batched kernel is as fast at 1024 bodies as at more).
    """
    tasks, index = [], 0
    variants = scenario.variants
    if chunks is None:
        chunks = 1 if workers <= 1 else max(1, math.ceil(2 * workers / len(variants)))
    for v in variants:
        eps = []
        for start, seed in scenario.episodes(v):
            eps.append((index, start, seed))
            index += 1
        k = min(max(chunks, math.ceil(len(eps) / MAX_BATCH)), len(eps))
        size = math.ceil(len(eps) / k)
        for c in range(0, len(eps), size):
            tasks.append({"variant": v.name, "episodes": eps[c : c + size]})
    max_time = {v.name: float(scenario.env_kwargs(v).get("max_time", 120.0)) for v in variants}
    dt = {v.name: float(scenario.env_kwargs(v).get("dt", 1e-3)) for v in variants}
    for t in tasks:
        steps = max_time[t["variant"]] / dt[t["variant"]]
        t["cost"] = steps * (10.0 + 2.0 * len(t["episodes"]))  # per-step overhead + per-body work (µs)
        t["sim_seconds"] = max_time[t["variant"]] * len(t["episodes"])
    return sorted(tasks, key=lambda t: -t["cost"])


def run_task(scenario, task: dict, *, controller=None, success=None, report=None) -> list[dict]:
    """Run one task; returns ``[(index, result dict), ...]``. Never raises (except KeyboardInterrupt)."""
    sc = scenario if isinstance(scenario, Scenario) else from_dict(scenario, deep=False)
    eps = task["episodes"]
    try:
        v = sc.variant(task["variant"])
        env = sc.make_env(v)
        spec = controller if controller is not None else v.controller
        params = {} if CT.is_object(spec) else dict(v.params)
        ctrl = CT.resolve(spec, env, **params)
        factory = None if CT.is_object(spec) else (lambda: CT.resolve(spec, env, **params))
        ref = env.config.reference
        options = [sc.start(s).options(ref) for _, s, _ in eps]
        res = run_batch(
            env,
            ctrl,
            options,
            [seed for _, _, seed in eps],
            record_every=sc.run.record_every,
            early_time=sc.run.early_time,
            convergence_threshold=sc.run.convergence_threshold,
            success=success,
            report=report,
            factory=factory,
        )
    except Interrupted as e:
        raise Interrupted(_label(sc, task, e.results)) from None
    except KeyboardInterrupt:
        raise
    except Exception as e:
        msg, tb = format_exception(e)
        res = error_rows(len(eps), msg, tb)
        if report is not None:
            report(task["sim_seconds"])
    return _label(sc, task, res)


def _label(sc, task, res):
    return [
        (index, {"index": index, "scenario": sc.name, "variant": task["variant"], "start": start, "seed": seed, **r})
        for (index, start, seed), r in zip(task["episodes"], res)
        if r is not None
    ]


# --------------------------------------------------------------------------- process pool
_QUEUE = None
#: seconds the workers get to return their interrupted batches after a stop, before they are killed
STOP_GRACE = 5.0


def _init_worker(q, parent):
    global _QUEUE
    _QUEUE = q
    signals.worker_init(parent)


def _pool_task(scenario_dict, task, success):
    def report(s):
        _QUEUE.put(s)

    with signals.worker_task():
        return run_task(scenario_dict, task, success=success, report=report)


def _ray_task(scenario_dict, task, success):
    return run_task(scenario_dict, task, success=success)


def capped_workers(scenario: Scenario, workers: int) -> int:
    """``workers`` capped at the number of episodes of ``scenario`` (more processes would have nothing to do)."""
    n = sum(len(scenario.episodes(v)) for v in scenario.variants)
    return max(1, min(int(workers), n))


def run_scenario(
    scenario: Scenario,
    *,
    workers: int = 1,
    backend: str = "process",
    address: str | None = None,
    progress: bool = True,
    controllers: dict | None = None,
    success=None,
    desc: str | None = None,
) -> RunResult:
    """Run every episode of ``scenario`` (see the module docstring).

    ``controllers`` maps variant names to controllers given from Python -- a
    controller object (used as it is), or a class or factory (called with the
    variant's params); those variants run in this process, and results.json
    records them (an object as not re-runnable). Before any episode runs,
    every controller is checked (:func:`pf_gym.bench.controllers.check`) and
    every episode's start (:func:`pf_gym.bench.preflight.check_starts`): a
    ``ValueError`` names what is wrong. ``workers`` is capped at the number of
    episodes (:func:`capped_workers`; ``RunResult.workers`` is the number
    used). ``success`` is passed to :func:`run_batch`. On Ctrl-C (or SIGTERM /
    SIGHUP under :func:`pf_gym.bench.signals.handle_stops`) the finished
    episodes are returned with ``interrupted=True``, and once such a signal
    was received every later call returns at once with no episodes; worker
    processes are stopped and never outlive the call (nor this process).
    """
    from tqdm.auto import tqdm

    integer(workers, "workers", lo=1)
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    workers = capped_workers(scenario, workers)
    if signals.received() is not None:  # a command already told to stop (e.g. between the runs of a loop) runs nothing
        return RunResult(scenario, [], interrupted=True, workers=workers, backend=backend)
    controllers = {**{v.name: v.controller for v in scenario.variants if not CT.is_spec(v.controller)}, **dict(controllers or {})}
    provenance = {}
    for v in scenario.variants:
        if v.name in controllers:
            c = controllers[v.name]
            params = {} if CT.is_object(c) else dict(v.params)
            provenance[v.name] = CT.check(c, scenario.make_env(v), params)
        else:
            provenance[v.name] = CT.describe(v.controller, v.params)
    for name in controllers:
        scenario.variant(name)
    check_starts(scenario)
    t0 = time.perf_counter()
    parallel = backend == "ray" or workers > 1
    tasks = plan(scenario, workers if parallel else 1)
    sd = scenario.to_dict()  # what the other processes run: the variants named by specs, file specs made absolute
    sd["variants"] = [{**d, "controller": CT.absolute(d["controller"])} for d in sd["variants"] if d["name"] not in controllers]
    if parallel and not _picklable(sd):
        parallel = False  # the scenario holds Python objects that cannot be sent to other processes
    local = [t for t in tasks if t["variant"] in controllers or not parallel]
    remote = [t for t in tasks if t not in local]
    total = sum(t["sim_seconds"] for t in tasks)
    results: dict = {}
    interrupted = False
    bar = None
    try:
        if progress and not kernels_cached():
            print("compiling kernels (first run only)…", file=sys.stderr, flush=True)
        warm_up(scenario, success)
        tqdm.monitor_interval = 0  # no monitor thread (it would be forked into the workers)
        bar = tqdm(
            total=total,
            unit="sim-s",
            desc=desc or scenario.name,
            disable=not progress,
            leave=False,
            bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sim-s [{elapsed}<{remaining}]",
        )
        if remote and backend == "ray":
            _run_ray(sd, remote, success, address, bar, results)
        elif remote:
            _run_pool(sd, remote, success, min(workers, len(remote)), bar, results)
        for t in local:
            for i, r in run_task(scenario, t, controller=controllers.get(t["variant"]), success=success, report=bar.update):
                results[i] = r
    except Interrupted as e:
        interrupted = True
        results.update(dict(e.results))
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
    rows = [results[i] for i in sorted(results)]
    trajs = {r["index"]: r.pop("trajectory", None) for r in rows}
    return RunResult(
        scenario,
        rows,
        {k: v for k, v in trajs.items() if v is not None},
        interrupted,
        time.perf_counter() - t0,
        workers,
        backend,
        provenance,
    )


def _picklable(obj) -> bool:
    import pickle

    try:
        pickle.dumps(obj)
    except Exception:
        return False
    return True


def _run_pool(sd, tasks, success, workers, bar, results) -> None:
    """Run ``tasks`` in ``workers`` processes; on a stop, collect what they return, then kill them (always)."""
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    q = ctx.Queue()
    ex = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(q, os.getpid()))
    futs: dict = {}
    procs: list = []
    try:
        for t in tasks:
            futs[ex.submit(_pool_task, sd, t, success)] = t
        procs = list((getattr(ex, "_processes", None) or {}).values())
        pending = set(futs)
        while pending:
            done, pending = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
            _drain(q, bar)
            for f in done:
                _collect(f, futs[f], sd, results)
        _drain(q, bar)
        ex.shutdown(wait=True)
    except KeyboardInterrupt:
        procs = procs or list((getattr(ex, "_processes", None) or {}).values())
        _stop(futs, procs, sd, results)
        raise
    finally:
        procs = procs or list((getattr(ex, "_processes", None) or {}).values())
        for p in procs:
            if p.is_alive():
                p.kill()
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.join(timeout=2.0)
        q.close()
        q.cancel_join_thread()


def _collect(f, t, sd, results) -> None:
    """The rows of a finished future (a worker that died: its task's episodes as errors)."""
    try:
        for i, r in f.result():
            results[i] = r
    except Interrupted as e:  # a worker stopped by a signal of its own: the run stops
        results.update(dict(e.results))
        raise
    except Exception as e:  # the worker process died: record the task's episodes
        msg, tb = format_exception(e)
        for (i, start, seed), r in zip(t["episodes"], error_rows(len(t["episodes"]), msg, tb)):
            results[i] = {"index": i, "scenario": sd["name"], "variant": t["variant"], "start": start, "seed": seed, **r}


def _stop(futs, procs, sd, results) -> None:
    """Stop the pool's tasks: queued ones are cancelled, running ones interrupted and their episodes collected."""
    for f in futs:
        f.cancel()
    for p in procs:  # a busy worker ends its batch ("interrupted" rows) and skips what is queued; an idle one ignores it
        try:
            os.kill(p.pid, signal.SIGINT)
        except (OSError, TypeError):
            pass
    live = {f for f in futs if not f.done()}
    deadline = time.monotonic() + STOP_GRACE
    while live and time.monotonic() < deadline:
        _, live = cf.wait(live, timeout=0.25)
    for f in futs:
        if f.done() and not f.cancelled():
            try:
                for i, r in f.result():
                    results[i] = r
            except Interrupted as e:
                results.update(dict(e.results))
            except BaseException:  # noqa: BLE001 - a skipped task, a worker killed: nothing to collect
                pass


def _drain(q, bar) -> None:
    while True:
        try:
            bar.update(q.get_nowait())
        except _queue.Empty:
            return


def _run_ray(sd, tasks, success, address, bar, results) -> None:
    try:
        import ray
    except ModuleNotFoundError:
        raise ValueError("--backend ray needs Ray: pip install 'pf_gym[ray]'") from None
    if not ray.is_initialized():
        ray.init(
            address=address,
            include_dashboard=False,
            log_to_driver=False,
            runtime_env={"env_vars": {"NUMBA_NUM_THREADS": os.environ.get("NUMBA_NUM_THREADS", "1")}},
        )
    remote = ray.remote(_ray_task)
    refs = {remote.remote(sd, t, success): t for t in tasks}
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1, timeout=1.0)
        for ref in done:
            t = refs[ref]
            try:
                for i, r in ray.get(ref):
                    results[i] = r
            except Exception as e:
                msg, tb = format_exception(e)
                for (i, start, seed), r in zip(t["episodes"], error_rows(len(t["episodes"]), msg, tb)):
                    results[i] = {"index": i, "scenario": sd["name"], "variant": t["variant"], "start": start, "seed": seed, **r}
            bar.update(t["sim_seconds"])
