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
    description = "..."

    [env]                        # PoseFollowing-v0 keywords (reference, dt, substeps, max_time, ...)
    [env.reference]              # or reference = "sine": a table (pf_gym.bench.run.references: waypoints,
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
    controller = "pose-following"   # a spec (pf_gym.bench.run.controllers): built-in name, "package.module:attr",
                                    # "path/to/file.py:attr", an entry-point name, "sb3:PATH", "learned-theta[:PATH]"
    params = {profile = "fast"}  # controller keywords: factory(env, **params)
    env = {timing_law = 14.445}  # overrides of [env] for this variant
    starts = ["a", "b"]          # restrict to these starts (default: all)

    kind = "..."                 # and [claims], [tune]: sections of a study (below)
"""

from __future__ import annotations

import ast
import dataclasses
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pf_gym._validate import integer, positive_number
from pf_gym.bench.run import controllers as specs
from pf_gym.bench.run import references as reftables
from pf_gym.bench.run import schema as tables
from pf_gym.envs.config import TaskConfig

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib


import numpy as np

from pf_gym.algebra import quat
from pf_gym.envs.starts import RANDOM_START_KEYS
from pf_gym.model.references import Reference

TOP_KEYS = ("name", "description", "env", "run", "starts", "variants")
VARIANT_KEYS = ("name", "label", "controller", "params", "env", "starts")
ENV_KEYS = TaskConfig.keywords()


@dataclass(frozen=True)
class Section:
    """A top-level key of a scenario file owned by a study (:func:`register_section`).

    ``validate(value, data, where)`` returns the value kept in ``Scenario.sections`` or raises ``ValueError``
    naming ``where``; ``check(scenario)``, when given, runs on the whole scenario once it is built (a section
    that needs it: ``[tune]`` builds the scenario it runs); ``figures(result, out) -> {name: path}``, when
    given, draws the figures of a run of a scenario holding the key (the paper's studies draw their Fig. 1 /
    Fig. 2 analogs; :func:`pf_gym.bench.run.results.figure_writers`).
    """

    validate: Callable
    check: Callable | None = None
    figures: Callable | None = None


#: top-level keys owned by a study: key -> :class:`Section`
SECTIONS: dict[str, Section] = {}


def register_section(key: str, validate, *, check=None, figures=None) -> None:
    """Let a scenario file hold the top-level key ``key``, validated by ``validate(value, data, where)``.

    ``data`` is the whole parsed file (a section may depend on another, as
    ``[claims]`` on ``kind``); ``validate`` returns the value to keep or raises
    ``ValueError`` naming ``where``. ``check`` and ``figures``: see
    :class:`Section`. Studies register their sections when imported
    (``pf_gym.bench`` imports them all).
    """
    if key in TOP_KEYS:
        raise ValueError(f"{key!r} is a key of the harness's own schema")
    SECTIONS[key] = Section(validate, check, figures)


#: at most this many seeds per start in one run (a million episodes per start is already days of compute): a larger
#: count is refused before anything is allocated
MAX_SEEDS = 1_000_000
#: the largest base seed (seeds are numpy generator seeds; seed + seeds stays below 2**63)
MAX_SEED = 2**62


@dataclass(frozen=True)
class RunSettings:
    """The ``[run]`` section (see the module docstring)."""

    seeds: int = 1
    seed: int = 0
    record_every: int = 10
    early_time: float = 3.0
    convergence_threshold: float = 1e-2

    def __post_init__(self):
        for name, lo, hi in (("seeds", 1, MAX_SEEDS), ("seed", 0, MAX_SEED), ("record_every", 0, None)):
            v = getattr(self, name)
            integer(v, f"[run] {name}", lo=lo, hi=hi)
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
    (:func:`pf_gym.bench.run.references.build`; their tables are cached on them)."""
    return reftables.build(value)


@dataclass
class Scenario:
    """A validated scenario (see the module docstring); build it with :func:`load_scenario`."""

    name: str
    description: str
    env: dict
    run: RunSettings
    starts: tuple
    variants: tuple
    source: str = "<dict>"
    #: the study sections of the file (module docstring), as their studies validated them
    sections: dict = field(default_factory=dict)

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

    def to_dict(self) -> dict:
        """The fully resolved scenario as plain data (what results.json stores; :func:`from_dict` inverts it)."""
        return {
            "name": self.name,
            "description": self.description,
            "env": tables.plain_copy(self.env),
            "run": dataclasses.asdict(self.run),
            "starts": [{"name": s.name, **tables.plain_copy(s.spec)} for s in self.starts],
            "variants": [variant_dict(v) for v in self.variants],
            **{k: tables.plain_copy(v) for k, v in self.sections.items()},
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
def check_env_table(env, where: str) -> dict:
    """An ``[env]`` table (or a variant's ``env``): every key a ``PoseFollowing-v0`` keyword, the reference buildable."""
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
    tables.unknown(data, TOP_KEYS + tuple(SECTIONS), source)
    name = tables.name(data.get("name"), f"{source}: name")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ValueError(f"{source}: description must be a string")
    env = check_env_table(data.get("env", {}), f"{source} [env]")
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
            specs.check_controller(spec)
        except ValueError as e:
            raise ValueError(f"{where} controller: {e}") from None
        params = dict(tables.table(v.get("params", {}), f"{where} params"))
        venv = check_env_table(v.get("env", {}), f"{where} env")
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
    sections = {}
    for key, section in SECTIONS.items():
        if key in data:
            sections[key] = section.validate(data[key], data, f"{source} [{key}]")
    sc = Scenario(name, description, env, run, starts, tuple(variants), source, sections)
    if deep:
        _deep_validate(sc)
        for key in sections:
            check = SECTIONS[key].check
            if check is not None:
                check(sc)  # a section that needs the whole scenario (``[tune]`` builds the scenario it runs)
    return sc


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
        params = {} if specs.is_object(v.controller) else v.params
        if specs.is_object(v.controller) and v.params:
            raise ValueError(f"{where} params: a controller object takes no params, got {sorted(v.params)}")
        try:
            specs.check(v.controller, sc.make_env(v), params)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{where} controller: {e}") from None


# --------------------------------------------------------------------------- loading
#: folders of built-in scenario files (importlib.resources traversables), registered by the studies that ship them
BUILTIN_FOLDERS: list = []


def register_builtin_scenarios(folder) -> None:
    """Make the ``*.toml`` files of ``folder`` (a package folder, ``importlib.resources.files(pkg) / name``)
    loadable by name with :func:`load_scenario`."""
    if folder not in BUILTIN_FOLDERS:
        BUILTIN_FOLDERS.append(folder)


def toml_names(folder) -> list[str]:
    """The names of the ``*.toml`` files in a package folder."""
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def builtin_names() -> list[str]:
    """Names of the built-in scenarios (the paper's studies: ``pf_gym/bench/paper/scenarios/``)."""
    return sorted({n for f in BUILTIN_FOLDERS for n in toml_names(f)})


def read_toml(name_or_path, folders, names: list, kind: str, path_hint: str) -> tuple[dict, str]:
    """``(data, source)`` of a built-in TOML file by name (one of ``names``, found in the first of ``folders`` --
    package folders -- that has it) or of a ``.toml`` file by path; ``ValueError`` naming the ``kind`` of file
    and the problem (missing, not UTF-8, unreadable, invalid TOML). ``source`` is ``NAME.toml`` for a built-in,
    else the path."""
    s = os.fspath(name_or_path)
    if s in names:
        folder = next(f for f in folders if (f / f"{s}.toml").is_file())
        text = (folder / f"{s}.toml").read_text(encoding="utf-8")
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
    """A built-in scenario by name, or a TOML file by path; validated (``ValueError`` naming the problem).

    Relative paths inside a file (controller files and models, Python references and disturbances) are taken
    from the file's folder (:func:`anchor_paths`), not from the current directory.
    """
    data, source = read_toml(name_or_path, BUILTIN_FOLDERS, builtin_names(), "scenario", "a .toml file")
    if os.fspath(name_or_path) not in builtin_names():  # a file: its relative paths are taken from its folder
        data = anchor_paths(data, Path(source).resolve().parent)
    return from_dict(data, source)


#: controller spec kinds whose argument is a path (``KIND:PATH``)
_PATH_KINDS = ("sb3", "learned-theta", "residual")


def _anchored_spec(spec, base: Path):
    """A ``path/to/file.py:attr`` or ``KIND:PATH`` spec with a relative path taken from ``base``; anything else as it is."""
    if not isinstance(spec, str):
        return spec
    kind, sep, arg = spec.partition(":")
    if sep and kind in _PATH_KINDS and arg and not os.path.isabs(os.path.expanduser(arg)):
        return f"{kind}:{base / arg}"
    target, sep, attr = spec.rpartition(":")
    if sep and target.endswith(".py") and not os.path.isabs(os.path.expanduser(target)):
        return f"{base / target}:{attr}"
    return spec


def _anchored_env(env, base: Path):
    if not isinstance(env, dict):
        return env
    env = dict(env)
    ref = env.get("reference")
    if isinstance(ref, dict) and ref.get("type") == "python":
        env["reference"] = {**ref, "spec": _anchored_spec(ref.get("spec"), base)}
    dist = env.get("disturbances")
    if isinstance(dist, list):
        env["disturbances"] = [
            {**d, "spec": _anchored_spec(d.get("spec"), base)} if isinstance(d, dict) and d.get("type") == "python" else d
            for d in dist
        ]
    return env


def anchor_paths(data: dict, base) -> dict:
    """Scenario (or suite task) data with every relative path in it taken from the folder ``base``.

    The paths: file and model specs of ``[[variants]]`` controllers (``path/to/file.py:attr``, ``sb3:PATH``,
    ``learned-theta:PATH``, ``residual:PATH``), and the ``spec`` of ``type = "python"`` references and
    disturbances in ``[env]`` and in each variant's ``env``. Absolute paths, module specs and names stay.
    """
    if not isinstance(data, dict):
        return data
    base = Path(base)
    out = dict(data)
    if "env" in out:
        out["env"] = _anchored_env(out["env"], base)
    if isinstance(out.get("variants"), list):
        out["variants"] = [
            {
                **v,
                "controller": _anchored_spec(v.get("controller"), base),
                **({"env": _anchored_env(v["env"], base)} if "env" in v else {}),
            }
            if isinstance(v, dict) and "controller" in v
            else v
            for v in out["variants"]
        ]
    return out


# ----------------------------------------------------------------------------------------------------
# Scenario starts: a ``[[starts]]`` table, validated, and its env reset options on a reference.

START_KEYS = ("name", "p", "v", "w", "q", "theta", "theta_dot", "attitude_ypr_deg", "qe_scalar_sign", "random_start", "seeds")


@dataclass(frozen=True)
class Start:
    """One ``[[starts]]`` entry; :meth:`options` turns it into env reset options.

    ``spec["seeds"] = k`` (optional) runs the start with the first ``k`` seeds
    of the run only: a start whose episodes the seed does not change (no random
    part, in an env without random disturbances) needs one.
    """

    name: str
    spec: dict = field(default_factory=dict)

    def seeds(self, seed_list: list) -> list:
        """The seeds this start runs with, out of the run's ``seed_list``."""
        k = self.spec.get("seeds")
        return list(seed_list) if k is None else list(seed_list)[:k]

    def options(self, ref: Reference) -> dict:
        """Reset options (``p, v, q, w, theta, theta_dot, random_start``) on reference ``ref``."""
        s = self.spec
        opts = {k: s[k] for k in ("v", "w", "theta_dot", "random_start") if k in s}
        theta = s.get("theta")
        if "p" in s:
            opts["p"] = list(map(float, s["p"]))
            if theta is None:
                theta = float(ref.project(np.asarray(opts["p"]))[0])
        if theta is None and "random_start" not in s:
            theta = ref.theta0
        if theta is not None:
            if not ref.theta0 <= theta <= ref.thetaf:
                raise ValueError(f"start {self.name!r}: theta must lie in [{ref.theta0}, {ref.thetaf}], got {theta}")
            opts["theta"] = float(theta)
        q = None
        if "q" in s:
            q = quat.normalize(np.asarray(s["q"], dtype=float), f"start {self.name!r}: q")
        elif "attitude_ypr_deg" in s:
            yaw, pitch, roll = np.radians(s["attitude_ypr_deg"])
            r = quat.mul(
                quat.mul(quat.from_axis_angle([0, 0, 1], yaw), quat.from_axis_angle([0, 1, 0], pitch)),
                quat.from_axis_angle([1, 0, 0], roll),
            )
            q = quat.mul(ref.attitude(theta), r)
        if "qe_scalar_sign" in s:
            if theta is None:
                raise ValueError(f"start {self.name!r}: qe_scalar_sign needs a definite start (p or theta)")
            if q is None:
                q = ref.attitude(theta)
            if np.sign(qe_scalar(q, ref, theta)) != s["qe_scalar_sign"]:
                q = -q
        if q is not None:
            opts["q"] = [float(c) for c in q]
        return opts


def qe_scalar(q, ref: Reference, theta) -> float:
    """Scalar part of the rotation of ``q̂_e``: ``(q ∘ q_d*(θ))_w`` (decides λ in eq. 10)."""
    return float(quat.mul(np.asarray(q, dtype=float), quat.conj(ref.attitude(theta)))[..., 0])


def check_start(d: dict, where: str) -> Start:
    d = dict(tables.table(d, where))
    tables.unknown(d, START_KEYS, where)
    name = tables.name(d.pop("name", None), f"{where} name")
    for key, n in (("p", 3), ("v", 3), ("w", 3), ("q", 4), ("attitude_ypr_deg", 3)):
        if key in d:
            d[key] = tables.vector(d[key], n, f"{where} {key}")
    for key in ("theta", "theta_dot"):
        if key in d:
            d[key] = tables.vector([d[key]], 1, f"{where} {key}")[0]
    if "q" in d and "attitude_ypr_deg" in d:
        raise ValueError(f"{where}: give q or attitude_ypr_deg, not both")
    if "seeds" in d and (isinstance(d["seeds"], bool) or not isinstance(d["seeds"], int) or d["seeds"] < 1):
        raise ValueError(f"{where} seeds must be a positive integer (run this start with the first k seeds), got {d['seeds']!r}")
    if "qe_scalar_sign" in d and d["qe_scalar_sign"] not in (1, -1):
        raise ValueError(f"{where} qe_scalar_sign must be 1 or -1, got {d['qe_scalar_sign']!r}")
    if "random_start" in d:
        rs = d["random_start"]
        if rs is not True and not isinstance(rs, dict):
            raise ValueError(f"{where} random_start must be true or a table, got {rs!r}")
        if isinstance(rs, dict):
            tables.unknown(rs, RANDOM_START_KEYS, f"{where} random_start")
        if "attitude_ypr_deg" in d or "qe_scalar_sign" in d:
            raise ValueError(f"{where}: attitude_ypr_deg / qe_scalar_sign need an explicit start, not random_start")
    return Start(name, d)


# ----------------------------------------------------------------------------------------------------
# Which controllers a run compares: ``--controllers`` entries and ``--param NAME.key=value`` on a scenario.
#
# The command line (``pf-gym bench``, ``montecarlo``, and later ``tune``) and the
# Python API share these: :func:`select_variants` turns ``"a,NAME=SPEC,..."`` and
# parameters into the variant tables of a scenario; every error is a
# ``ValueError`` naming the bad entry. Values are parsed as data, never
# evaluated: TOML first (``3``, ``0.5``, ``true``, ``[3, 6]``, ``"fast"``), then a
# Python literal (``ast.literal_eval``), else the bare string (``fast``).


#: the longest ``--param`` value and its deepest nesting (brackets and braces): longer or deeper is refused
MAX_PARAM_CHARS = 10_000
MAX_PARAM_DEPTH = 16


def parse_value(text: str):
    """A ``--param`` value: TOML (``3``, ``0.5``, ``true``, ``[3, 6]``, ``"fast"``), else a Python literal, else the bare string.

    ``ValueError`` for a value longer than :data:`MAX_PARAM_CHARS` characters or nested deeper than
    :data:`MAX_PARAM_DEPTH` (the message stays short: it does not repeat the value).
    """
    if len(text) > MAX_PARAM_CHARS:
        raise ValueError(f"a value of {len(text):,} characters; at most {MAX_PARAM_CHARS:,} (put large data in a file)")
    depth = deepest = 0
    for ch in text:
        depth += ch in "[{("
        depth -= ch in "]})"
        deepest = max(deepest, depth)
    if deepest > MAX_PARAM_DEPTH:
        raise ValueError(f"a value nested {deepest} levels deep; at most {MAX_PARAM_DEPTH}")
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        pass
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError, MemoryError, RecursionError):
        return text


def parse_params(items) -> dict:
    """``{variant: {key: value}}`` from ``--param NAME.key=value`` strings (``ValueError`` naming the bad one)."""
    out: dict = {}
    for item in items:
        left, sep, raw = item.partition("=")
        name, dot, key = left.rpartition(".")
        if not sep or not dot or not name or not key.isidentifier():
            raise ValueError(f"--param: expected NAME.key=value (NAME a variant, key a parameter name), got {item!r}")
        try:
            value = parse_value(raw)
        except ValueError as e:
            raise ValueError(f"--param {left}: {e}") from None
        out.setdefault(name, {})[key] = value
    return out


def with_params(variants: list, params: dict) -> list:
    names = [v["name"] for v in variants]
    unknown = sorted(set(params) - set(names))
    if unknown:
        raise ValueError(f"--param: unknown variant(s) {unknown}; the run's variants: {names}")
    for v in variants:
        if v["name"] in params:
            v["params"] = {**v.get("params", {}), **params[v["name"]]}
    return variants


#: a variant's name on the command line (``NAME=SPEC``)
VARIANT_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*")


def _file_part(spec: str) -> str:
    """The file of a ``path/to/file.py[:attr]`` spec (the text before the last ``:``, when it ends in ``.py``)."""
    head, sep, _ = spec.rpartition(":")
    return head if sep and head.endswith(".py") else spec


def _looks_like_file(spec: str) -> bool:
    return _file_part(spec).endswith(".py")


def _names_file(spec: str) -> bool:
    """Whether ``spec`` is a file spec whose file exists (relative paths: from the current directory)."""
    return _looks_like_file(spec) and Path(_file_part(spec)).expanduser().is_file()


def select_variants(sc, controllers: str | None, params: dict) -> list:
    """The variant tables of a run: the scenario's, or those named by ``controllers``, with ``params`` applied.

    ``controllers`` is a comma-separated list of the scenario's variant names,
    controller specs (the variant is named by its spec) and ``NAME=SPEC``
    entries; ``params`` maps variant names to parameters (:func:`parse_params`).
    """
    known = {v.name: v for v in sc.variants}
    if controllers is None:
        return with_params([variant_dict(v) for v in sc.variants], params)
    from pf_gym.bench.run import controllers as specs

    if not isinstance(controllers, str):
        raise ValueError(f"--controllers must be a comma-separated string of names and specs, got {type(controllers).__name__}")
    entries = [c.strip() for c in controllers.split(",") if c.strip()]
    if not entries:
        raise ValueError("--controllers: give at least one name")
    variants = []
    for e in entries:
        name, sep, spec = e.partition("=")
        if sep and VARIANT_NAME.fullmatch(name.strip()) and _names_file(e) and not _names_file(spec.strip()):
            sep = ""  # `runs=2/ctrl.py:C` names an existing file whose path holds "=": the spec alone, as meant
        elif sep and VARIANT_NAME.fullmatch(name.strip()) and not _names_file(spec.strip()) and "=" in e and _looks_like_file(e):
            raise ValueError(
                f"--controllers: {e!r}: read as NAME={spec.strip()!r}, but no file {_file_part(spec.strip())!r} exists; a file "
                f"whose path holds '=' is given as NAME=PATH:attr (the first '=' ends the name), e.g. mine={e}"
            )
        if sep and not VARIANT_NAME.fullmatch(name.strip()):  # no NAME= before it: a spec whose path holds "="
            if not (e.endswith(".py") or ":" in e or "/" in e):
                raise ValueError(
                    f"--controllers: {e!r}: write NAME=SPEC with a NAME of letters, digits, '_', '-' or '.' "
                    "(a spec whose path holds '=' may be given alone, or as NAME=SPEC)"
                )
            sep = ""
        if not sep:
            name, spec = e, e
        name, spec = name.strip(), spec.strip()
        if not sep and name in known:
            variants.append(variant_dict(known[name]))
            continue
        try:
            specs.parse_spec(spec)
        except ValueError as err:
            if sep or not str(err).startswith("unknown controller"):
                raise ValueError(f"--controllers: {err}") from None
            raise ValueError(
                f"--controllers: unknown controller {spec!r}; valid: the scenario's variants {sorted(known)} or the specs {specs.valid_specs()}"
            ) from None
        variants.append({"name": name, "controller": spec})
    names = [v["name"] for v in variants]
    if len(set(names)) != len(names):
        raise ValueError(f"--controllers: repeated name(s) in {names}")
    return with_params(variants, params)


def scenario_env(sc, spec) -> dict:
    """The ``env`` overrides of the scenario's first variant whose controller is ``spec`` (``{}`` if none).

    A controller named by its spec on a scenario meets the plant the scenario
    gives that controller: pose-tracking on study 1 the scenario's timing law
    ``T`` (the comparison stays the paper's).
    """
    for v in sc.variants:
        if specs.is_spec(v.controller) and v.controller == spec:
            return dict(v.env)
    return {}


def with_scenario_env(sc, variants: list) -> list:
    """``variants`` (from :func:`select_variants`), those named by a bare spec given :func:`scenario_env`."""
    return [v if "env" in v else {**v, "env": scenario_env(sc, v["controller"])} for v in variants]
