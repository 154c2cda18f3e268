"""Benchmark scenarios: TOML data files, validated on load.

A scenario is a plant (``[env]``: keywords of ``PoseFollowing-v0``), a list of
starts (``[[starts]]``: reset options), a list of named controller variants
(``[[variants]]``) and run settings (``[run]``). Every variant is run from every
start (or from the starts it lists) with the same seeds, so that all
controllers of one comparison meet identical starts and disturbance draws
(common random numbers). The built-in files live in ``pf_gym/bench/scenarios/``;
:func:`load_scenario` takes a built-in name or a path.

Layout (every key is checked; an unknown key or a bad value is a ``ValueError``
naming the file, the section and the key)::

    name = "..."                 # required
    kind = "generic"             # "tracking-vs-following" | "stability" | "generic": figures and claims
    description = "..."

    [env]                        # PoseFollowing-v0 keywords (reference, dt, substeps, max_time, ...)
    [env.reference]              # or reference = "sine": a table (pf_gym.bench.reftables: waypoints,
                                 # helix, line, sine, spatial, python)
    [[env.disturbances]]         # pf_gym.model.disturbances specs, as tables with a "type" key
                                 # (type = "python", spec = "module:attr": a user-defined disturbance)

    [run]
    seeds = 1                    # episodes per (variant, start): seeds seed, seed+1, ...
    seed = 0
    record_every = 10            # keep every k-th step of the trajectories (metrics use every step)
    early_time = 3.0             # s: "first seconds" window of the start-up metrics
    convergence_threshold = 1e-2 # pose error (m and rad) below which the body counts as on the path

    [[starts]]                   # reset options; default one start on the path at θ0, at rest
    name = "..."
    p = [x, y, z]                # world position; θ0 = closest path point unless theta is given
    theta = 0.0
    attitude_ypr_deg = [yaw, pitch, roll]   # q = q_d(θ0) ∘ Rz(yaw) Ry(pitch) Rx(roll)
    q = [w, x, y, z]             # or an explicit attitude
    qe_scalar_sign = -1          # choose the sign of q so that the scalar part of q_e has this sign
    v, w, theta_dot              # optional initial velocities
    random_start = {radius = 3.0, max_angle = 3.14159, theta = [0.0, 0.1]}
    seeds = 1                    # run this start with the first k seeds only (one: the seed changes nothing)

    [[variants]]
    name = "..."                 # unique
    label = "..."                # for figures and tables (default: name)
    controller = "pose-following"   # a spec (pf_gym.bench.controllers): built-in name, "package.module:attr",
                                    # "path/to/file.py:attr", an entry-point name, "sb3:PATH", "learned-theta[:PATH]"
    params = {profile = "fast"}  # controller keywords: factory(env, **params)
    env = {timing_law = 14.445}  # overrides of [env] for this variant
    starts = ["a", "b"]          # restrict to these starts (default: all)

    [claims]                     # settings of the claim checks of this kind (pf_gym.bench.claims)

    [tune]                       # what a seed of `pf-gym tune` draws (Scenario.tuning; bench/reproduce ignore it):
    description = "..."          # e.g. study 1, whose episodes are the same for every seed
    env = {...}                  # updates [env] ([[tune.env.disturbances]]: random ones)
    starts = [...]               # replaces [[starts]] ([[tune.starts]] tables)
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from pf_gym._validate import integer, positive_number
from pf_gym.bench import controllers, reftables, tables
from pf_gym.bench.starts import START_KEYS, Start, check_start, qe_scalar  # noqa: F401 - re-exported
from pf_gym.envs.config import TaskConfig

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

KINDS = ("generic", "tracking-vs-following", "stability")
TOP_KEYS = ("name", "kind", "description", "env", "run", "starts", "variants", "claims", "tune")
TUNE_KEYS = ("description", "env", "starts")
VARIANT_KEYS = ("name", "label", "controller", "params", "env", "starts")
ENV_KEYS = TaskConfig.keywords()
#: claim settings accepted per kind (defaults in pf_gym.bench.claims)
CLAIM_KEYS = {
    "generic": (),
    "tracking-vs-following": (
        "tracking",
        "following",
        "clear_margin",
        "visible_error",
        "almost_none_ratio",
        "recovered_tolerance",
        "theta_dot_tolerance",
    ),
    "stability": ("profiles", "ablation", "ablation_reference", "final_tolerance", "theta_dot_tolerance"),
}


@dataclass(frozen=True)
class RunSettings:
    """The ``[run]`` section (see the module docstring)."""

    seeds: int = 1
    seed: int = 0
    record_every: int = 10
    early_time: float = 3.0
    convergence_threshold: float = 1e-2

    def __post_init__(self):
        for name, lo in (("seeds", 1), ("seed", 0), ("record_every", 0)):
            v = getattr(self, name)
            integer(v, f"[run] {name}", lo=lo)
        for name in ("early_time", "convergence_threshold"):
            v = getattr(self, name)
            positive_number(v, f"[run] {name}")

    @property
    def seed_list(self) -> list[int]:
        return [self.seed + i for i in range(self.seeds)]


@dataclass(frozen=True)
class Variant:
    """One named controller variant: controller spec (or, from Python, a controller object, class or factory) + params + env overrides."""

    name: str
    controller: object
    params: dict = field(default_factory=dict)
    env: dict = field(default_factory=dict)
    label: str = ""
    starts: tuple | None = None

    @property
    def display(self) -> str:
        return self.label or self.name


def cached_reference(value):
    """The reference of a name, an ``[env.reference]`` table or a reference object, built once per process
    (:func:`pf_gym.bench.reftables.build`; their tables are cached on them)."""
    return reftables.build(value)


@dataclass
class Scenario:
    """A validated scenario (see the module docstring); build it with :func:`load_scenario`."""

    name: str
    kind: str
    description: str
    env: dict
    run: RunSettings
    starts: tuple
    variants: tuple
    claims: dict
    source: str = "<dict>"
    #: the ``[tune]`` table (module docstring)
    tune: dict = field(default_factory=dict)

    # -- lookup
    def variant(self, name: str) -> Variant:
        for v in self.variants:
            if v.name == name:
                return v
        raise ValueError(f"unknown variant {name!r} in scenario {self.name!r}; valid: {[v.name for v in self.variants]}")

    def start(self, name: str) -> Start:
        for s in self.starts:
            if s.name == name:
                return s
        raise ValueError(f"unknown start {name!r} in scenario {self.name!r}; valid: {[s.name for s in self.starts]}")

    def env_kwargs(self, variant: Variant) -> dict:
        """Keywords of the variant's env: ``[env]`` updated by the variant's ``env`` table."""
        kw = tables.plain_copy(self.env)
        kw.update(tables.plain_copy(variant.env))
        return kw

    def make_env(self, variant: Variant):
        """The variant's ``PoseFollowingEnv`` (built-in references are shared within the process)."""
        from pf_gym.envs.pose_following import PoseFollowingEnv

        kw = self.env_kwargs(variant)
        kw["reference"] = cached_reference(kw.get("reference", "spatial"))
        return PoseFollowingEnv(**kw)

    def episodes(self, variant: Variant) -> list[tuple[str, int]]:
        """``(start name, seed)`` of the variant's episodes, in a fixed order."""
        names = variant.starts if variant.starts is not None else [s.name for s in self.starts]
        seeds = self.run.seed_list
        return [(n, seed) for n in names for seed in self.start(n).seeds(seeds)]

    # -- derived scenarios
    def replace(
        self,
        *,
        seeds: int | None = None,
        seed: int | None = None,
        variants=None,
        max_time: float | None = None,
        record_every: int | None = None,
    ) -> "Scenario":
        """A copy with other seeds / variants / horizon (validated again)."""
        d = self.to_dict()
        if seeds is not None:
            d["run"]["seeds"] = seeds
        if seed is not None:
            d["run"]["seed"] = seed
        if record_every is not None:
            d["run"]["record_every"] = record_every
        if max_time is not None:
            d["env"]["max_time"] = max_time
        if variants is not None:
            d["variants"] = [v if isinstance(v, dict) else variant_dict(v) for v in variants]
        return from_dict(d, self.source)

    def tuning(self) -> "Scenario":
        """The scenario ``pf-gym tune`` runs: ``[env]`` updated by ``[tune] env``, the starts replaced by
        ``[tune] starts`` (when given), without the ``[tune]`` table; ``self`` as it is without one."""
        if not self.tune:
            return self
        d = self.to_dict()
        t = d.pop("tune")
        d["env"].update(tables.plain_copy(t.get("env", {})))
        if "starts" in t:
            d["starts"] = tables.plain_copy(t["starts"])
            for v in d["variants"]:
                v.pop("starts", None)  # the variants' start names are those of [[starts]]
        return from_dict(d, f"{self.source} [tune]")

    def to_dict(self) -> dict:
        """The fully resolved scenario as plain data (what results.json stores; :func:`from_dict` inverts it)."""
        return {
            "name": self.name,
            "kind": self.kind,
            "description": self.description,
            "env": tables.plain_copy(self.env),
            "run": dataclasses.asdict(self.run),
            "starts": [{"name": s.name, **tables.plain_copy(s.spec)} for s in self.starts],
            "variants": [variant_dict(v) for v in self.variants],
            "claims": tables.plain_copy(self.claims),
            **({"tune": tables.plain_copy(self.tune)} if self.tune else {}),
        }


def variant_dict(v: Variant) -> dict:
    """A variant as plain data (a table of ``[[variants]]``)."""
    d = {"name": v.name, "controller": v.controller, "params": tables.plain_copy(v.params), "env": tables.plain_copy(v.env)}
    if v.label:
        d["label"] = v.label
    if v.starts is not None:
        d["starts"] = list(v.starts)
    return d


# --------------------------------------------------------------------------- validation
def _check_env(env: dict, where: str) -> dict:
    env = dict(tables.table(env, where))
    tables.unknown(env, ENV_KEYS, where)
    if "reference" in env:
        _check_reference(env["reference"], f"{where} reference")
    return env


def _check_reference(value, where: str) -> None:
    """A reference name, table or object; tables are built here (once per process), so that a bad key fails on load."""
    if not isinstance(value, (str, dict)) and not hasattr(value, "table"):
        raise ValueError(f"{where} must be a reference name, an [env.reference] table or a Reference, got {value!r}")
    if isinstance(value, dict):
        reftables.build(value, where)


def _validate_env(kw: dict, where: str) -> TaskConfig:
    kw = dict(kw)
    try:
        kw["reference"] = cached_reference(kw.get("reference", "spatial"))
        return TaskConfig(**kw)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: {e}") from None


def from_dict(data: dict, source: str = "<dict>", deep: bool = True) -> Scenario:
    """Validate plain scenario data (a parsed TOML file or :meth:`Scenario.to_dict`).

    ``deep`` also builds every variant's env config, resolves every start and
    constructs the baseline controllers, so that a bad value fails here.
    """
    data = tables.plain_copy(tables.table(data, source))
    tables.unknown(data, TOP_KEYS, source)
    name = tables.name(data.get("name"), f"{source}: name")
    kind = data.get("kind", "generic")
    if kind not in KINDS:
        raise ValueError(f"{source}: kind must be one of {list(KINDS)}, got {kind!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ValueError(f"{source}: description must be a string")
    env = _check_env(data.get("env", {}), f"{source} [env]")
    run_d = dict(tables.table(data.get("run", {}), f"{source} [run]"))
    tables.unknown(run_d, [f.name for f in dataclasses.fields(RunSettings)], f"{source} [run]")
    try:
        run = RunSettings(**run_d)
    except ValueError as e:
        raise ValueError(f"{source}: {e}") from None
    starts_raw = data.get("starts", [{"name": "on-path"}])
    if not isinstance(starts_raw, list) or not starts_raw:
        raise ValueError(f"{source}: starts must be a non-empty array of tables")
    starts = tuple(check_start(s, f"{source} starts[{i}]") for i, s in enumerate(starts_raw))
    tables.unique([s.name for s in starts], f"{source}: start names")
    variants_raw = data.get("variants")
    if not isinstance(variants_raw, list) or not variants_raw:
        raise ValueError(f"{source}: variants must be a non-empty array of tables")
    start_names = [s.name for s in starts]
    variants = []
    for i, v in enumerate(variants_raw):
        where = f"{source} variants[{i}]"
        v = dict(tables.table(v, where))
        tables.unknown(v, VARIANT_KEYS, where)
        vname = tables.name(v.get("name"), f"{where} name")
        spec = v.get("controller")
        try:
            controllers.check_controller(spec)
        except ValueError as e:
            raise ValueError(f"{where} controller: {e}") from None
        params = dict(tables.table(v.get("params", {}), f"{where} params"))
        venv = _check_env(v.get("env", {}), f"{where} env")
        vstarts = v.get("starts")
        if vstarts is not None:
            if not isinstance(vstarts, list) or not vstarts:
                raise ValueError(f"{where} starts must be a non-empty list of start names")
            bad = [s for s in vstarts if s not in start_names]
            if bad:
                raise ValueError(f"{where} starts: unknown start(s) {bad}; valid: {start_names}")
            vstarts = tuple(vstarts)
        label = v.get("label", "")
        if not isinstance(label, str):
            raise ValueError(f"{where} label must be a string")
        variants.append(Variant(vname, spec, params, venv, label, vstarts))
    tables.unique([v.name for v in variants], f"{source}: variant names")
    claims = dict(tables.table(data.get("claims", {}), f"{source} [claims]"))
    tables.unknown(claims, CLAIM_KEYS[kind], f"{source} [claims]")
    tune = _check_tune(data.get("tune", {}), f"{source} [tune]")
    sc = Scenario(name, kind, description, env, run, starts, tuple(variants), claims, source, tune)
    if deep:
        _deep_validate(sc)
        sc.tuning()  # a bad [tune] value fails on load too
    return sc


def _check_tune(t, where: str) -> dict:
    t = dict(tables.table(t, where))
    tables.unknown(t, TUNE_KEYS, where)
    if not isinstance(t.get("description", ""), str):
        raise ValueError(f"{where} description must be a string")
    if "env" in t:
        t["env"] = _check_env(t["env"], f"{where} env")
    if "starts" in t:
        if not isinstance(t["starts"], list) or not t["starts"]:
            raise ValueError(f"{where} starts must be a non-empty array of tables")
        for i, s in enumerate(t["starts"]):
            check_start(s, f"{where} starts[{i}]")
    return t


def _deep_validate(sc: Scenario) -> None:
    """Build every variant's env config, resolve every start and check every controller (load it, construct it once)."""
    resolved = {}
    for i, v in enumerate(sc.variants):
        where = f"{sc.source} variants[{i}] ({v.name!r})"
        cfg = _validate_env(sc.env_kwargs(v), f"{where} env")
        ref = cfg.reference
        for s in (sc.start(n) for n in (v.starts or [s.name for s in sc.starts])):
            if (id(ref), s.name) not in resolved:
                try:
                    resolved[(id(ref), s.name)] = s.options(ref)
                except ValueError as e:
                    raise ValueError(f"{sc.source} start {s.name!r}: {e}") from None
        params = {} if controllers.is_object(v.controller) else v.params
        if controllers.is_object(v.controller) and v.params:
            raise ValueError(f"{where} params: a controller object takes no params, got {sorted(v.params)}")
        try:
            controllers.check(v.controller, sc.make_env(v), params)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{where} controller: {e}") from None


# --------------------------------------------------------------------------- loading
def builtin_names() -> list[str]:
    """Names of the scenarios shipped in ``pf_gym/bench/scenarios/``."""
    root = resources.files("pf_gym.bench") / "scenarios"
    return sorted(p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))


def read_toml(name_or_path, folder: str, names: list, kind: str, path_hint: str) -> tuple[dict, str]:
    """``(data, source)`` of a built-in TOML file of ``pf_gym/bench/FOLDER`` by name (one of ``names``) or of a
    ``.toml`` file by path; ``ValueError`` naming the ``kind`` of file and the problem (missing, not UTF-8,
    unreadable, invalid TOML). ``source`` is ``NAME.toml`` for a built-in, else the path."""
    s = os.fspath(name_or_path)
    if s in names:
        text = (resources.files("pf_gym.bench") / folder / f"{s}.toml").read_text(encoding="utf-8")
        source = f"{s}.toml"
    elif s.endswith(".toml") or os.sep in s:
        path = Path(s)
        if not path.is_file():
            raise ValueError(f"{kind} file {s!r} does not exist")
        source = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as e:
            raise ValueError(f"{kind} file {s!r} is not UTF-8 text (byte {e.object[e.start]:#04x} at offset {e.start})") from None
        except OSError as e:
            raise ValueError(f"cannot read the {kind} file {s!r}: {e.strerror or e}") from None
    else:
        raise ValueError(f"unknown {kind} {s!r}; valid names: {names} (or a path to {path_hint})")
    try:
        return tomllib.loads(text), source
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{source}: invalid TOML: {e}") from None


def load_scenario(name_or_path) -> Scenario:
    """A built-in scenario by name, or a TOML file by path; validated (``ValueError`` naming the problem)."""
    data, source = read_toml(name_or_path, "scenarios", builtin_names(), "scenario", "a .toml file")
    return from_dict(data, source)
