"""Run a scenario: every variant from every start with every seed, in-process, in a process pool or on Ray.

The unit of work is a *task*: one variant and a chunk of its episodes, run as
one batch (:func:`pf_gym.bench.run.episodes.run_batch`, so the compiled batched
kernels do the work wherever it runs). :func:`plan` makes the tasks; a
backend (:mod:`pf_gym.bench.run.backends`) runs them -- in this process
(``workers=1``), in ``K`` local processes (``workers=K``), or as Ray tasks
(``backend="ray"``: ``pip install 'pf_gym[ray]'``; a local instance, or the
cluster at ``address``). Tasks are plain data (the scenario's resolved dict),
so each runs the same everywhere, and every episode's numbers depend only on
its variant, start and seed: the rows are the same bit for bit on every
backend, for any number of workers, any chunking and any order in which the
chunks finish. A task that raises records all its episodes as errors (with
their seeds); a task whose worker died is run again (``retries`` times), then
recorded as errors naming the reason; the other tasks complete.

Results arrive chunk by chunk; with ``journal=PATH`` each chunk is appended to
the run's journal as it arrives (:mod:`pf_gym.bench.run.journal`), so a run killed
outright keeps what finished.

Before the first episode every controller and every episode's start are
checked (:mod:`pf_gym.bench.run.runner`) and the kernels compiled in this
process, so that forked workers inherit them. Pool workers die with this
process; on a stop (Ctrl-C, or SIGTERM / SIGHUP under
:func:`pf_gym.bench.run.signals.handle_stops`) the queued tasks are never started,
the running ones return their episodes (the unfinished ones as
``"interrupted"``; Ray's in-flight tasks are cancelled), and the workers are
stopped.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np
from gymnasium.utils import seeding

from pf_gym._validate import integer
from pf_gym.algebra.compiled import announce_compiling
from pf_gym.bench.run import backends, signals
from pf_gym.bench.run import controllers as ctrl_specs
from pf_gym.bench.run.episodes import Interrupted, error_rows, format_exception, run_batch
from pf_gym.bench.run.scenario import Scenario, from_dict

BACKENDS = backends.BACKENDS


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
    #: per variant, the provenance of its controller (:func:`pf_gym.bench.run.controllers.describe`)
    controllers: dict = field(default_factory=dict)
    #: the delivered chunks in the order they arrived (:meth:`pf_gym.bench.run.backends.Chunk.record`)
    chunks: list = field(default_factory=list)
    #: the journal the chunks were appended to (:mod:`pf_gym.bench.run.journal`), if any
    journal: object = None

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
    for k, t in enumerate(tasks):
        t["id"] = k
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
        params = {} if ctrl_specs.is_object(spec) else dict(v.params)
        ctrl = ctrl_specs.resolve(spec, env, **params)
        factory = None if ctrl_specs.is_object(spec) else (lambda: ctrl_specs.resolve(spec, env, **params))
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
        signals.stop_if_output_closed(e)  # a closed output pipe stops the run; it is no episode's error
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


def capped_workers(scenario: Scenario, workers: int) -> int:
    """``workers`` capped at the number of episodes of ``scenario`` (more processes would have nothing to do)."""
    n = sum(len(scenario.episodes(v)) for v in scenario.variants)
    return max(1, min(int(workers), n))


@dataclass(frozen=True)
class RunOptions:
    """How a run executes -- never what it computes: the backend, its workers and address, retries, progress.

    Every command and study that runs scenarios passes these on unchanged
    (:func:`run_scenario`'s keywords of the same names).
    """

    workers: int | None = None
    backend: str = "process"
    address: str | None = None
    retries: int = backends.RETRIES
    progress: bool = True
    stall_timeout: float | None = backends.STALL_TIMEOUT

    def keywords(self) -> dict:
        """The keywords of :func:`run_scenario`."""
        return dataclasses.asdict(self)


def run_scenario(
    scenario: Scenario,
    *,
    workers: int | None = None,
    backend: str = "process",
    address: str | None = None,
    progress: bool = True,
    controllers: dict | None = None,
    success=None,
    desc: str | None = None,
    retries: int = backends.RETRIES,
    journal=None,
    chunks: int | None = None,
    stall_timeout: float | None = backends.STALL_TIMEOUT,
) -> RunResult:
    """Run every episode of ``scenario`` (see the module docstring).

    ``controllers`` maps variant names to controllers given from Python -- a
    controller object (used as it is), or a class or factory (called with the
    variant's params); those variants run in this process, and results.json
    records them (an object as not re-runnable). Before any episode runs,
    every controller is checked (:func:`pf_gym.bench.run.controllers.check`) and
    every episode's start (:func:`pf_gym.bench.run.runner.check_starts`): a
    ``ValueError`` names what is wrong. ``workers`` is capped at the number of
    episodes (:func:`capped_workers`; ``RunResult.workers`` is the number
    used); ``None`` means 1 with ``backend="process"`` and every CPU of the
    cluster with ``"ray"``. ``retries``: how many times a chunk whose worker
    died is run again. ``journal``: a file to append every finished chunk to
    (:mod:`pf_gym.bench.run.journal`). ``chunks``: chunks per variant (default:
    enough for every worker, at most :data:`MAX_BATCH` episodes each). ``stall_timeout``: seconds a pool
    worker may go without finishing a period of its batch before its chunk is given up as hung
    (:data:`pf_gym.bench.run.backends.STALL_TIMEOUT`; ``None``: never).
    ``success`` is passed to :func:`run_batch`. On Ctrl-C (or SIGTERM /
    SIGHUP under :func:`pf_gym.bench.run.signals.handle_stops`) the finished
    episodes are returned with ``interrupted=True``, and once such a signal
    was received every later call returns at once with no episodes; worker
    processes are stopped and never outlive the call (nor this process).
    """
    from tqdm.auto import tqdm

    integer(workers, "workers", lo=1, allow_none=True)
    integer(retries, "retries", lo=0)
    integer(chunks, "chunks", lo=1, allow_none=True)
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    engine = backends.make(backend, workers or 1, address=address, retries=retries, stall_timeout=stall_timeout)
    if backend == "ray":
        engine.requested = workers
    if signals.received() is not None:  # a command already told to stop (e.g. between the runs of a loop) runs nothing
        return RunResult(scenario, [], interrupted=True, workers=capped_workers(scenario, workers or 1), backend=backend)
    if controllers is not None and not isinstance(controllers, dict):
        raise ValueError(f"controllers must be a dict {{name: controller, class or factory}}, got {type(controllers).__name__}")
    for name in controllers or {}:
        if not isinstance(name, str) or not name:
            raise ValueError(f"controllers: a variant name must be a non-empty string, got {name!r}")
    scenario = with_variants(scenario, controllers)
    controllers = {
        **{v.name: v.controller for v in scenario.variants if not ctrl_specs.is_spec(v.controller)},
        **dict(controllers or {}),
    }
    provenance = {}
    for v in scenario.variants:
        if v.name in controllers:
            c = controllers[v.name]
            params = {} if ctrl_specs.is_object(c) else dict(v.params)
            provenance[v.name] = ctrl_specs.check(c, scenario.make_env(v), params)
        else:
            provenance[v.name] = ctrl_specs.describe(v.controller, v.params)
    for name in controllers:
        scenario.variant(name)
    check_starts(scenario)
    t0 = time.perf_counter()
    workers = capped_workers(scenario, engine.concurrency() if backend == "ray" else (workers or 1))
    engine.workers = workers
    parallel = backend == "ray" or workers > 1
    tasks = plan(scenario, workers if parallel else 1, chunks)
    sd = scenario.to_dict()  # what the other processes run: the variants named by specs, file specs made absolute
    sd["variants"] = [
        {**d, "controller": ctrl_specs.absolute(d["controller"])} for d in sd["variants"] if d["name"] not in controllers
    ]
    if parallel and not _picklable(sd):
        parallel = False  # the scenario holds Python objects that cannot be sent to other processes
    local = [t for t in tasks if t["variant"] in controllers or not parallel]
    remote = [t for t in tasks if t["variant"] not in controllers and parallel]
    total = sum(t["sim_seconds"] for t in tasks)
    results: dict = {}
    delivered: list = []
    log = _open_journal(journal, scenario, provenance, success, backend, workers, tasks)
    interrupted = False
    bar = None

    def deliver(chunk):
        for i, r in chunk.rows:
            results[i] = r
        delivered.append(chunk.record())
        if log is not None:
            log.append(chunk)

    try:
        if progress and not kernels_cached():
            announce_compiling()  # once per process
        warm_up(scenario, success, progress=progress)
        tqdm.monitor_interval = 0  # no monitor thread (it would be forked into the workers)
        bar = tqdm(
            total=total,
            unit="sim-s",
            desc=desc or scenario.name,
            disable=not progress,
            leave=False,
            bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sim-s [{elapsed}<{remaining}]",
        )
        if remote:
            engine.run(backends.Work(run_task, sd, success), remote, deliver, bar.update)
        if local:
            backends.make("process", 1).run(backends.Work(run_task, scenario, success, controllers), local, deliver, bar.update)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
        if log is not None:
            log.close()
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
        delivered,
        None if log is None else log.path,
    )


def with_variants(scenario, controllers):
    """``scenario`` with a variant (no params) for every name of ``controllers`` it does not have (a controller given
    from Python runs beside the scenario's own, like ``--controllers NAME=SPEC`` on the command line)."""
    names = {v.name for v in scenario.variants}
    new = [n for n in (controllers or {}) if n not in names]
    if not new:
        return scenario
    return scenario.replace(variants=[*scenario.variants, *({"name": n, "controller": controllers[n]} for n in new)])


def _open_journal(path, scenario, provenance, success, backend, workers, tasks):
    if path is None:
        return None
    from pf_gym.bench.run.journal import Journal
    from pf_gym.bench.run.provenance import run_header

    facts = {
        "backend": backend,
        "workers": workers,
        "planned_episodes": sum(len(t["episodes"]) for t in tasks),
        "tasks": len(tasks),
    }
    return Journal(path, {**run_header(scenario, provenance), "success": success, "run": facts})


def _picklable(obj) -> bool:
    import pickle

    try:
        pickle.dumps(obj)
    except Exception:
        return False
    return True


# ----------------------------------------------------------------------------------------------------
# Before the first episode of a run: every start checked, the compiled kernels ready.
#
# * :func:`check_starts` -- every start of every variant as its env would draw
#   it for the first episode (that seed's generator, disturbance draws first,
#   then the start: the order of :meth:`pf_gym.envs.simulator.Batch.reset_rows`)
#   and checked by the env's own rules (:func:`pf_gym.envs.starts.initial_state`),
#   so that a start the env rejects is a ``ValueError`` naming the variant, the
#   start and the seed before any episode runs, not a row of errors after it.
# * :func:`warm_up` -- compiles (or loads from numba's cache) the kernels of a
#   run in this process with a few control periods of one body, before the
#   progress bar starts; worker processes forked afterwards inherit them.
#   :func:`kernels_cached` tells whether numba's cache holds them (if not, the
#   command says "compiling kernels (first run only)…").

_WARM: set = set()  # what this process has compiled: "env" and the built-in controllers' names


def check_starts(scenario) -> None:
    """Raise ``ValueError`` naming variant, start and seed if the env rejects a start of the scenario.

    Each start of each variant is drawn with the generator of its first
    episode: a start given by values is checked completely; a random start
    has its settings checked, while a draw that leaves the env's limits for
    some other seed stays that episode's error (a result of the draw, not of
    the file).
    """
    from pf_gym.envs.starts import draw_episode

    for v in scenario.variants:
        cfg = scenario.make_env(v).config
        seen = set()
        for start, seed in scenario.episodes(v):
            if start in seen:
                continue
            seen.add(start)
            try:
                options = scenario.start(start).options(cfg.reference)
                draw_episode(cfg, seeding.np_random(int(seed))[0], options)
            except ValueError as e:
                raise ValueError(f"{scenario.source}: variant {v.name!r}, start {start!r}, seed {seed}: {e}") from None


def kernels_cached() -> bool:
    """Whether numba's on-disk cache holds the env's and the harness's main kernels (``True`` when unsure)."""
    try:
        from pf_gym.bench.run import episodes as recorder
        from pf_gym.bench.run import metrics
        from pf_gym.envs import kernel

        kernels = (kernel.step_batch, kernel.reset_batch, metrics.acc_update, metrics.acc_begin, recorder.record_rows)
        return all(os.path.exists(k._cache._cache_file._index_path) for k in kernels)
    except (AttributeError, ImportError):  # another numba: do not guess
        return True


class _Still:
    """Zero action: compiles the env's and the harness's kernels without a controller's."""

    batched = True

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation)
        return np.zeros(obs.shape[:-1] + (7,)), state


def warm_up(scenario, success=None, progress: bool = False) -> None:
    """Run one body for three control periods per built-in controller of ``scenario`` (once per process).

    Compiles every kernel a run needs (with ``progress``, one line per kernel
    compiled on stderr, see :func:`pf_gym.algebra.compiled.precompile`); a
    controller from a plug-in or a saved model is not run (only the env's and
    the harness's kernels are). Nothing of this is kept: the run's episodes
    start from their own seeds as always. Any failure is left for the run
    itself to report.
    """
    from baselines.fused import fused_law
    from pf_gym.algebra.compiled import compile_progress, precompile
    from pf_gym.bench.run.episodes import run_batch
    from pf_gym.bench.run.scenario import cached_reference
    from pf_gym.envs.pose_following import PoseFollowingEnv
    from pf_gym.envs.simulator import Batch

    todo = {}
    for v in scenario.variants:
        kind, name = ctrl_specs.parse_spec(v.controller) if ctrl_specs.is_spec(v.controller) else (None, None)
        key = name if kind == "baseline" else "env"
        if key not in _WARM and key not in todo:
            todo[key] = v
    runs, jobs = [], []
    for key, v in todo.items():
        try:
            kw = scenario.env_kwargs(v)
            kw["reference"] = cached_reference(kw.get("reference", "spatial"))
            kw["max_time"] = 3 * float(kw.get("dt", 1e-3))
            kw.pop("disturbances", None)
            env = PoseFollowingEnv(**kw)
            ctrl = _Still() if key == "env" else ctrl_specs.resolve(v.controller, env, **v.params)
            law, batch = fused_law(ctrl, env.config), Batch(env.config, 1)
            jobs += batch.kernel_jobs(step=law is None) + (law.kernel_jobs(batch) if law is not None else [])
            runs.append((env, ctrl))
        except Exception:  # noqa: BLE001 - the run reports what is wrong with its variants
            pass
        _WARM.add(key)
    try:
        precompile(jobs, progress=progress)
    except Exception:  # noqa: BLE001 - left for the run to report
        pass
    with compile_progress(progress=progress):  # the harness's own kernels, compiled by the runs below
        for env, ctrl in runs:
            try:
                run = scenario.run
                run_batch(env, ctrl, [{}], [0], record_every=1, early_time=run.early_time, success=success)
            except Exception:  # noqa: BLE001 - the run reports what is wrong with its variants
                pass


#: the built-in laws :func:`compile_kernels` compiles, fused with the env (pose-tracking shares the PD law's kernels)
COMPILED_LAWS = ("pose-following", "pose-following-local", "decoupled-pd")


def _compile_units() -> list:
    """:func:`compile_kernels`'s units of work, each ``(label, CPU-seconds estimate, function)``: a unit's kernels
    are compiled by one process, so that parallel parts do not compile the same kernel twice."""
    from baselines import make
    from baselines.fused import fused_law
    from pf_gym.algebra.compiled import compile_progress, precompile
    from pf_gym.bench.run.scenario import cached_reference
    from pf_gym.envs.pose_following import PoseFollowingEnv
    from pf_gym.envs.simulator import Batch

    def env():
        return PoseFollowingEnv(reference=cached_reference("spatial"), max_time=3e-3)

    def fused(name):
        def unit(progress):
            e = env()
            ctrl = make(name, e)
            law, batch = fused_law(ctrl, e.config), Batch(e.config, 1)
            precompile(law.kernel_jobs(batch), progress=progress)
            obs, _ = e.reset(seed=0)
            with compile_progress(progress=progress):
                ctrl.predict(obs[None, :])  # its law on a batch of observations (the predict path)

        return unit

    def harness(progress):
        e = env()
        precompile(Batch(e.config, 1).kernel_jobs(), progress=progress)
        with compile_progress(progress=progress):
            for every in (1, 0):  # with and without a recorded trajectory
                run_batch(e, _Still(), [{}], [0], record_every=every)

    def learning(progress):  # the θ-policy's batched env (its features with and without preview) and Residual-v0
        from pf_gym.rl.residual import ResidualEnv
        from pf_gym.rl.vec_env import ThetaPolicyBatch

        with compile_progress(progress=progress):
            for preview in (False, True):
                b = ThetaPolicyBatch(2, preview=preview, max_time=0.05)
                b.reset_rows([0, 1], [0, 1])
                b.step(np.zeros((2,) + b.action_space.shape))
            r = ResidualEnv(max_time=0.05)
            r.reset(seed=0)
            r.step(np.zeros(r.action_space.shape))

    units = [("env and harness", 20.0, harness), ("learning envs", 8.0, learning)]
    return units + [(name, cost, fused(name)) for name, cost in zip(COMPILED_LAWS, (17.0, 5.0, 5.0))]


def compile_kernels(part: int = 0, parts: int = 1, *, progress: bool = False) -> list:
    """Compile (or load from the cache) the kernels of the env, the harness, the learning envs and the built-in laws: part ``part`` of
    ``parts`` (``pf-gym compile --jobs N`` runs the ``N`` parts in parallel processes). Returns the labels of the
    units this part did.

    The units are dealt out largest first, each to the part with the least work so far, so that the parts take
    about equally long; no kernel is in two units. Kernels of plug-ins, of the MPC controllers and of a saved
    model are not among them (a run compiles those itself).
    """
    integer(parts, "parts", lo=1)
    integer(part, "part", lo=0, hi=parts - 1)
    load = [0.0] * parts
    mine = []
    for label, cost, unit in sorted(_compile_units(), key=lambda u: -u[1]):
        k = min(range(parts), key=lambda i: load[i])
        load[k] += cost
        if k == part:
            unit(progress)
            mine.append(label)
    return mine
