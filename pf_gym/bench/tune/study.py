"""Equal tuning effort: per controller an optuna study over its parameters, judged on held-out seeds.

Protocol (``pf-gym tune``; :func:`prepare`, then :func:`tune`)
-------------------------------------------------------------
* The tuning scenario is the scenario's :meth:`~pf_gym.bench.run.scenario.Scenario.tuning` (its
  ``[tune]`` table says what a seed draws), with the env's ``arrival_radius`` set to the
  ``[run] convergence_threshold`` unless the scenario sets one: an episode that reaches θf
  farther than that from ``p_d(θf)`` has failed ("finished off the path").
* Every controller gets one study with ``optuna.samplers.TPESampler(seed=K)`` -- the same K,
  the same number of trials N and the same training seeds for all of them -- over its space
  (:mod:`pf_gym.bench.tune.space`).
* A trial runs the controller with the trial's parameters on every start × training seed as
  one batch (:func:`pf_gym.bench.run.runner.run_scenario`). Its value is the mean over those
  episodes of the tuning score ``score + W_DEVIATION · ∫|ℓ|dt``
  (:func:`pf_gym.model.score.tuning_score`: the composite score, which charges a failed
  episode its penalty and the full time limit, plus the lag along the path it does not
  see). An episode that raised makes the trial ``FAIL`` (recorded with the reason, no value);
  it still counts against the budget.
* The winner (the best value; the first such trial on ties) and the defaults (the factory's
  parameters with the fixed ones) are then run on the held-out test seeds: mean and 95 % CI.

:func:`evaluate` is one trial as a pure function of (scenario data, variants with their
parameters, seeds); the studies only ask and tell (optuna's ask/tell interface). Trial k of
every controller runs in one :func:`evaluate` call: the studies are independent, so the result
is that of running them one after another, for any ``workers``.

On a cluster (``backend="ray"``) the studies stay in this process and each round's episodes --
every controller's trial k on every start × training seed, in chunks -- are Ray tasks, so the
search is the serial one, trial for trial, for a fixed seed and trial count. Trials are not
asked ahead (Ray Tune's optuna searcher with several trials at once, or several optuna workers
sharing a storage): TPE's k-th suggestion is a function of the values of trials 0 … k−1, so a
trial asked before those are told is another search, and one that depends on which trials
finished first.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from pf_gym.bench.run import controllers as ctrl_specs
from pf_gym.bench.run.backends import STALL_TIMEOUT
from pf_gym.bench.run.runner import run_scenario
from pf_gym.bench.run.scenario import Scenario, from_dict, select_variants, with_scenario_env
from pf_gym.bench.tune import space as search_space
from pf_gym.bench.tune.sections import tune_section, tuning_of
from pf_gym.bench.tune.tuned import Evaluation, episode_value  # noqa: F401 - episode_value re-exported

OBJECTIVE = (
    "mean over the episodes (every start x seed) of score + 10 * int|lag| dt, lower is better; score = completion time "
    "+ 10 * int d_perp dt + 100 * failed (pf_gym.model.score; a failed episode -- diverged, timed out or finished "
    "farther than arrival_radius from the path's end -- is charged max_time and the penalty)"
)
#: the sampler every study uses (its seed is the ``seed`` of :func:`tune`)
SAMPLER = "TPESampler"


def evaluate(
    scenario: dict,
    variants: list,
    seeds: range,
    *,
    workers: int | None = None,
    backend: str = "process",
    address=None,
    retries: int = 2,
    stall_timeout: float | None = STALL_TIMEOUT,
    effort_weight: float = 0.0,
) -> dict:
    """``{variant name: Evaluation}`` of ``variants`` (variant tables with their parameters) on ``seeds``.

    A pure function of its arguments: ``scenario`` is plain scenario data
    (:meth:`~pf_gym.bench.run.scenario.Scenario.to_dict`), its variants replaced by
    ``variants`` and its seeds by ``seeds`` (a range); every episode of every
    variant runs through :func:`~pf_gym.bench.run.runner.run_scenario`. A Ctrl-C
    is a ``KeyboardInterrupt``.
    """
    d = {**scenario, "variants": list(variants), "run": {**scenario["run"], "seed": seeds.start, "seeds": len(seeds)}}
    sc = from_dict(d, scenario.get("name", "<tune>"), deep=False)
    res = run_scenario(
        sc, workers=workers, backend=backend, address=address, retries=retries, progress=False, stall_timeout=stall_timeout
    )
    if res.interrupted:
        raise KeyboardInterrupt
    by = res.by_variant()
    return {v["name"]: Evaluation.of(by.get(v["name"], []), effort_weight) for v in variants}


@dataclass(frozen=True)
class Target:
    """One controller to tune: its name (label), spec, fixed parameters, env overrides and space."""

    name: str
    spec: str
    fixed: dict
    env: dict
    space: dict
    label: str = ""
    #: the factory's parameters with the fixed ones: what the defaults run with
    defaults: dict = field(default_factory=dict)

    def variant(self, params: dict, name: str | None = None) -> dict:
        """The variant table of this controller with ``params`` on top of the fixed ones."""
        return {
            "name": name or self.name,
            "controller": self.spec,
            "params": {**self.fixed, **params},
            "env": dict(self.env),
            "label": self.label or self.name,
        }


@dataclass
class Plan:
    """What :func:`tune` runs: the tuning scenario, the controllers and the seeds (validated by :func:`prepare`)."""

    scenario: Scenario
    source: str
    targets: list
    train_seeds: range
    test_seeds: range
    #: what a seed draws (the scenario's ``[tune] description``)
    description: str = ""
    #: whether a seed changes anything (:func:`draws_per_seed`); if not, the test seeds repeat the training episodes
    seeded: bool = True


def seed_range(text, what: str, default_start: int = 0) -> range:
    """``"N"`` (N seeds from ``default_start``) or ``"A:B"`` (seeds A, …, B−1) as a range; ``ValueError`` naming ``what``."""
    s = str(text).strip()
    a, sep, b = s.partition(":")
    try:
        r = range(int(a), int(b)) if sep else range(default_start, default_start + int(a))
    except ValueError:
        r = None
    if r is None or len(r) < 1 or r.start < 0:
        raise ValueError(f"{what}: expected N (a positive count) or A:B (seeds A..B-1, 0 <= A < B), got {text!r}")
    return r


def tuning_scenario(sc: Scenario) -> Scenario:
    """:func:`pf_gym.bench.tune.sections.tuning_of` with ``arrival_radius`` = ``[run] convergence_threshold`` unless the
    scenario sets one (``arrival_radius = false``, no judgement, is replaced too: a tuner must not be raced)."""
    t = tuning_of(sc)
    if t.env.get("arrival_radius") not in (None, False):
        return t
    d = t.to_dict()
    d["env"]["arrival_radius"] = t.run.convergence_threshold
    return from_dict(d, t.source)


def draws_per_seed(sc: Scenario) -> bool:
    """Whether the seed changes an episode of ``sc``: a random start, or a disturbance that draws (a python one may)."""
    from pf_gym.model import disturbances as dist

    drawing = (
        dist.WrenchNoise,
        dist.ObservationNoise,
        dist.MassRandomization,
        dist.RandomPulse,
        dist.RandomWind,
        dist.ModelMismatch,
    )
    if any("random_start" in s.spec for s in sc.starts):
        return True
    for v in sc.variants:
        specs = dist.parse_all(sc.env_kwargs(v).get("disturbances"))
        if any(isinstance(d, (*drawing, dist.CallableDisturbance)) for d in specs):
            return True
    return False


def _spec(controller, name: str) -> str:
    if ctrl_specs.is_spec(controller):
        return ctrl_specs.absolute(controller)
    from pf_gym import _plugins

    path = None if ctrl_specs.is_object(controller) else _plugins.import_path(controller)
    if path is None:
        raise ValueError(f"controller {name!r}: tuned.json names controllers by spec; give it as package.module:attr")
    return path


def prepare(
    sc: Scenario, controllers: str | None, params: dict, spaces: dict, train_seeds: range, test_seeds: range, source=None
) -> Plan:
    """Validate everything before any trial: the scenario, the controllers, their spaces and the seeds.

    ``controllers`` and ``params`` as for :func:`~pf_gym.bench.run.scenario.select_variants`
    (a controller named by its bare spec meets the env the scenario gives that
    spec: :func:`~pf_gym.bench.run.controllers.with_scenario_env`); ``spaces`` from
    :func:`~pf_gym.bench.tune.space.parse_space`. The controller is constructed
    at the fixed parameters and at :func:`~pf_gym.bench.tune.space.probe_points`
    of its space. ``ValueError`` names what is wrong.
    """
    overlap = sorted(set(train_seeds) & set(test_seeds))
    if overlap:
        raise ValueError(
            f"--train-seeds and --test-seeds must not overlap; both hold {overlap[:5]}{' …' if len(overlap) > 5 else ''}"
        )
    tsc = tuning_scenario(sc)
    variants = with_scenario_env(tsc, select_variants(tsc, controllers, params))
    unknown = sorted(set(spaces) - {v["name"] for v in variants})
    if unknown:
        raise ValueError(f"--space: unknown controller(s) {unknown}; the run's controllers: {[v['name'] for v in variants]}")
    base = tsc.replace(variants=variants)  # validates every variant: env, starts, the controller at its fixed params
    targets = []
    for v in base.variants:
        spec = _spec(v.controller, v.name)
        space = search_space.controller_space(v.name, spec, dict(v.params), spaces.get(v.name))
        env = base.make_env(v)
        for point in search_space.probe_points(space):
            try:
                ctrl_specs.check(spec, env, {**v.params, **point})
            except ValueError as e:
                raise ValueError(f"controller {v.name!r}: its space includes {point}, which it refuses: {e}") from None
        defaults = ctrl_specs.describe(spec, dict(v.params))["params"]
        targets.append(Target(v.name, spec, dict(v.params), dict(v.env), space, v.label, defaults))
    src = str(source if source is not None else sc.source)
    return Plan(base, src, targets, train_seeds, test_seeds, tune_section(sc).get("description", ""), draws_per_seed(base))


@dataclass
class ControllerResult:
    """The study of one controller: the trial history, the winner, and winner and defaults on the seeds."""

    target: Target
    history: list = field(default_factory=list)
    best: dict | None = None  #: the winning trial's history entry
    test: Evaluation | None = None
    default_train: Evaluation | None = None
    default_test: Evaluation | None = None
    #: seconds spent on this controller's trials (its study; the compilation and the final runs excluded)
    wall_time: float = 0.0


@dataclass
class TuneResult:
    """Everything :func:`tune` did (:mod:`pf_gym.bench.tune.report` writes it)."""

    plan: Plan
    trials: int
    seed: int
    results: list
    optuna_version: str
    interrupted: bool = False
    wall_time: float = 0.0
    workers: int | str = 1
    backend: str = "process"
    effort_weight: float = 0.0


def _entry(number: int, params: dict, ev: Evaluation) -> dict:
    return {
        "number": number,
        "params": dict(params),
        "score": ev.value,
        "state": "FAIL" if ev.failure else "COMPLETE",
        "failed_episodes": ev.failed_episodes,
        "mean_composite_score": ev.mean_score,
        "mean_effort": ev.mean_effort,
        **({"failure": ev.failure} if ev.failure else {}),
    }


def tune(
    plan: Plan,
    trials: int,
    seed: int = 0,
    *,
    workers: int | None = None,
    backend: str = "process",
    address=None,
    retries: int = 2,
    stall_timeout: float | None = STALL_TIMEOUT,
    progress=True,
    effort_weight: float = 0.0,
    warm_up: bool = True,
) -> TuneResult:
    """Run the studies of ``plan`` (module docstring): ``trials`` trials each, then the winners and defaults on the seeds.

    On Ctrl-C the finished trials are kept and ``interrupted`` is set (the
    winners are then not run on the test seeds).
    """
    import optuna
    from tqdm.auto import tqdm

    from pf_gym._validate import integer

    integer(trials, "trials", lo=1)
    integer(seed, "seed", lo=0)
    if isinstance(effort_weight, bool) or not isinstance(effort_weight, (int, float)) or not effort_weight >= 0:
        raise ValueError(f"effort_weight must be a finite number >= 0 (s per N·s), got {effort_weight!r}")
    t0 = time.perf_counter()
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sd = plan.scenario.to_dict()
    kw = dict(
        workers=workers,
        backend=backend,
        address=address,
        retries=retries,
        stall_timeout=stall_timeout,
        effort_weight=float(effort_weight),
    )
    results = [ControllerResult(t) for t in plan.targets]
    studies = [optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=seed)) for _ in plan.targets]
    dists = [search_space.distributions(t.space) for t in plan.targets]
    bar = tqdm(
        total=trials * len(plan.targets), unit="trial", desc=f"tune {plan.scenario.name}", disable=not progress, leave=False
    )
    interrupted = False
    if warm_up:
        _warm_up(sd, plan)
    try:
        try:
            for k in range(trials):
                asked = [study.ask(d) for study, d in zip(studies, dists)]
                variants = [t.variant(tr.params, f"trial-{i}") for i, (t, tr) in enumerate(zip(plan.targets, asked))]
                evs = {}
                for v, res in zip(variants, results):  # one controller at a time: each study's wall time
                    t1 = time.perf_counter()
                    evs.update(evaluate(sd, [v], plan.train_seeds, **kw))
                    res.wall_time += time.perf_counter() - t1
                for i, (study, tr, res) in enumerate(zip(studies, asked, results)):
                    ev = evs[f"trial-{i}"]
                    if ev.failure:
                        study.tell(tr, state=optuna.trial.TrialState.FAIL)
                    else:
                        study.tell(tr, ev.value)
                    res.history.append(_entry(k, tr.params, ev))
                bar.update(len(plan.targets))
                bar.set_postfix_str("best " + ", ".join(f"{r.target.name} {_best(r)}" for r in results))
        except KeyboardInterrupt:
            interrupted = True
        for res in results:
            done = [h for h in res.history if h["state"] == "COMPLETE"]
            res.best = min(done, key=lambda h: (h["score"], h["number"])) if done else None
        if not interrupted:
            try:
                _final(sd, plan, results, kw)
            except KeyboardInterrupt:
                interrupted = True
    finally:
        bar.close()
        optuna.logging.set_verbosity(verbosity)
    used = workers if workers is not None else ("every CPU of the cluster" if backend == "ray" else 1)
    return TuneResult(
        plan,
        trials,
        seed,
        results,
        optuna.__version__,
        interrupted,
        time.perf_counter() - t0,
        used,
        backend,
        float(effort_weight),
    )


def _warm_up(sd: dict, plan: Plan) -> None:
    """Every controller for three control periods on one training seed, untimed: the kernels are compiled (or
    loaded) here, so that no study's wall time holds the compilation."""
    dt = float(sd["env"].get("dt", 1e-3))
    d = {**sd, "env": {**sd["env"], "max_time": 3 * dt}}
    d["variants"] = [t.variant({}, f"warm-{i}") for i, t in enumerate(plan.targets)]
    d["run"] = {**sd["run"], "seed": plan.train_seeds.start, "seeds": 1}
    run_scenario(from_dict(d, sd.get("name", "<tune>"), deep=False), progress=False)


def _final(sd: dict, plan: Plan, results: list, kw: dict) -> None:
    """The winners and the defaults on the test seeds, the defaults on the training seeds."""
    finals = []
    for i, res in enumerate(results):
        if res.best is not None:
            finals.append(res.target.variant(res.best["params"], f"tuned-{i}"))
        finals.append(res.target.variant({}, f"default-{i}"))
    test = evaluate(sd, finals, plan.test_seeds, **kw)
    train = evaluate(sd, [v for v in finals if v["name"].startswith("default-")], plan.train_seeds, **kw)
    for i, res in enumerate(results):
        res.test = test.get(f"tuned-{i}")
        res.default_test = test[f"default-{i}"]
        res.default_train = train[f"default-{i}"]


def _best(res: ControllerResult) -> str:
    vals = [h["score"] for h in res.history if h["score"] is not None]
    return f"{min(vals):.2f}" if vals else "-"
