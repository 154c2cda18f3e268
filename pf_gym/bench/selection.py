"""Which controllers a run compares: ``--controllers`` entries and ``--param NAME.key=value`` on a scenario.

The command line (``pf-gym bench``, ``montecarlo``, and later ``tune``) and the
Python API share these: :func:`select_variants` turns ``"a,NAME=SPEC,..."`` and
parameters into the variant tables of a scenario; every error is a
``ValueError`` naming the bad entry. Values are parsed as data, never
evaluated: TOML first (``3``, ``0.5``, ``true``, ``[3, 6]``, ``"fast"``), then a
Python literal (``ast.literal_eval``), else the bare string (``fast``).
"""

from __future__ import annotations

import ast

from pf_gym.bench import controllers as CT
from pf_gym.bench.scenarios import variant_dict

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib


def parse_value(text: str):
    """A ``--param`` value: TOML (``3``, ``0.5``, ``true``, ``[3, 6]``, ``"fast"``), else a Python literal, else the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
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
        out.setdefault(name, {})[key] = parse_value(raw)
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


def select_variants(sc, controllers: str | None, params: dict) -> list:
    """The variant tables of a run: the scenario's, or those named by ``controllers``, with ``params`` applied.

    ``controllers`` is a comma-separated list of the scenario's variant names,
    controller specs (the variant is named by its spec) and ``NAME=SPEC``
    entries; ``params`` maps variant names to parameters (:func:`parse_params`).
    """
    known = {v.name: v for v in sc.variants}
    if controllers is None:
        return with_params([variant_dict(v) for v in sc.variants], params)
    entries = [c.strip() for c in controllers.split(",") if c.strip()]
    if not entries:
        raise ValueError("--controllers: give at least one name")
    variants = []
    for e in entries:
        name, sep, spec = e.partition("=")
        if not sep:
            name, spec = e, e
        name, spec = name.strip(), spec.strip()
        if not sep and name in known:
            variants.append(variant_dict(known[name]))
            continue
        try:
            CT.parse_spec(spec)
        except ValueError as err:
            if sep or not str(err).startswith("unknown controller"):
                raise ValueError(f"--controllers: {err}") from None
            raise ValueError(
                f"--controllers: unknown controller {spec!r}; valid: the scenario's variants {sorted(known)} or the specs {CT.valid_specs()}"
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
        if CT.is_spec(v.controller) and v.controller == spec:
            return dict(v.env)
    return {}


def with_scenario_env(sc, variants: list) -> list:
    """``variants`` (from :func:`select_variants`), those named by a bare spec given :func:`scenario_env`."""
    return [v if "env" in v else {**v, "env": scenario_env(sc, v["controller"])} for v in variants]
