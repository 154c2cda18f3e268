"""What results.json records of a scenario: plain data that re-creates it, or says why it cannot.

:func:`scenario_record` turns a :class:`~pf_gym.bench.run.scenario.Scenario` --
which from Python may hold a reference object, disturbance objects or
callables, controller objects -- into JSON data that
:func:`pf_gym.bench.run.scenario.from_dict` accepts again. A part that cannot be
re-created (an object without an import path) is recorded by description with
``"rerunnable": false`` and a ``"reason"``; :func:`not_rerunnable` lists them.
Nothing here raises on a user's object: the last resort is its ``repr``.
"""

from __future__ import annotations

import dataclasses
import math

from pf_gym import _plugins
from pf_gym.bench.run import controllers as specs
from pf_gym.bench.run import files as io
from pf_gym.bench.run import references as reftables
from pf_gym.envs.config import TaskConfig
from pf_gym.model import disturbances as dist


def plain(x):
    """JSON data from anything: containers recursively, numpy to Python, non-finite floats to ``None``, objects to ``repr``."""
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return x
    if isinstance(x, int):
        return x
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if hasattr(x, "tolist") and hasattr(x, "dtype"):
        return plain(x.tolist())
    if hasattr(x, "item") and callable(x.item):
        try:
            return plain(x.item())
        except Exception:
            pass
    return repr(x)


def _type_of(spec) -> str | None:
    return next((k for k, c in dist.SPECS.items() if type(spec) is c), None)


def disturbance_record(d):
    """A disturbance as a table: tables as given, spec objects by their fields, callables by spec or import path."""
    if isinstance(d, dict):
        out = plain(d)
        if d.get("type") == "python" and isinstance(d.get("spec"), str):
            try:
                out["source"] = {k: v for k, v in _plugins.load(d["spec"])[1].items() if k != "spec"}
            except ValueError as e:
                out["source"] = {"error": str(e)}
        return out
    if isinstance(d, dist.CallableDisturbance) or (callable(d) and not dataclasses.is_dataclass(d)):
        spec = d.spec if isinstance(d, dist.CallableDisturbance) else None
        fn = d.fn if isinstance(d, dist.CallableDisturbance) else d
        spec = spec or _plugins.import_path(fn)
        if spec is not None:
            return disturbance_record({"type": "python", "spec": spec})
        return {
            "type": "python",
            "spec": None,
            "object": repr(fn),
            "rerunnable": False,
            "reason": f"disturbance callable {fn!r} from Python has no import path (give it as type = 'python', spec = 'module:attr')",
        }
    kind = _type_of(d)
    if kind is not None:
        return {"type": kind, **plain(dataclasses.asdict(d))}
    return {"type": None, "object": repr(d), "rerunnable": False, "reason": f"unknown disturbance object {d!r}"}


def env_record(env: dict) -> dict:
    """An ``[env]`` table as JSON data (reference and disturbances by :func:`reftables.record` / :func:`disturbance_record`)."""
    out = {}
    for k, v in env.items():
        if k == "reference":
            out[k] = reftables.record(v)
        elif k == "disturbances":
            items = v if isinstance(v, (list, tuple)) else [v]
            out[k] = [disturbance_record(d) for d in items]
        else:
            out[k] = plain(v)
    return out


def controller_record(controller):
    """The ``controller`` of a recorded variant: its spec, or ``None`` for an object (see the variant's provenance)."""
    if specs.is_spec(controller):
        return controller
    path = None if specs.is_object(controller) else _plugins.import_path(controller)
    return path


def scenario_record(sc, controllers: dict | None = None) -> dict:
    """``sc.to_dict()`` as JSON data (module docstring).

    ``controllers`` maps variant names to the provenance of the controller
    that actually ran (:func:`pf_gym.bench.run.controllers.describe`), when it was
    given from Python in place of the variant's own: its spec is recorded, or
    ``None`` for an object -- never the variant's placeholder.
    """
    d = sc.to_dict()
    d["env"] = env_record(d["env"])
    for v in d["variants"]:
        c = v["controller"]
        prov = (controllers or {}).get(v["name"])
        if prov is not None and prov.get("spec") != c:
            c = prov.get("object") or prov.get("spec")
            v["controller"] = prov.get("spec")
        else:
            v["controller"] = controller_record(c)
        if v["controller"] is None:
            v["controller_object"] = plain(c)
        v["env"] = env_record(v["env"])
        v["params"] = plain(v["params"])
    d["starts"] = plain(d["starts"])
    for key in sc.sections:  # a study's sections (the paper's [claims], [tune]) as plain data
        d[key] = plain(d[key])
    return d


def not_rerunnable(record, where: str = "") -> list[str]:
    """``"where: reason"`` for every part of a record marked ``"rerunnable": false``."""
    out = []
    if isinstance(record, dict):
        if record.get("rerunnable") is False:
            out.append(f"{where}: {record.get('reason', 'not re-runnable')}")
        for k, v in record.items():
            out += not_rerunnable(v, f"{where}.{k}" if where else str(k))
    elif isinstance(record, list):
        for i, v in enumerate(record):
            out += not_rerunnable(v, f"{where}[{i}]")
    return out


def changed_sources(record, where: str = "") -> list[str]:
    """``"where: what changed"`` for every recorded ``source`` (file / module / distribution) that differs now."""
    out = []
    if isinstance(record, dict):
        src = record.get("source")
        if isinstance(src, dict):
            out += [f"{where}: {c}" for c in _plugins.changed_sources(src)]
        for k, v in record.items():
            if k != "source":
                out += changed_sources(v, f"{where}.{k}" if where else str(k))
    elif isinstance(record, list):
        for i, v in enumerate(record):
            out += changed_sources(v, f"{where}[{i}]")
    return out


def strip_sources(env: dict) -> dict:
    """An env record without the ``source`` provenance of its python reference and disturbances (what from_dict takes).

    A ``python`` item whose source is a file takes the recorded absolute ``path:attr`` as its ``spec``, so that
    a record re-runs from any directory (the spec as given may be relative to the directory of the run).
    """

    def strip(d):
        if not isinstance(d, dict):
            return d
        src = d.get("source")
        out = {k: v for k, v in d.items() if k != "source"}
        if isinstance(src, dict) and src.get("kind") == "file" and src.get("path") and src.get("attr") and "spec" in out:
            out["spec"] = f"{src['path']}:{src['attr']}"
        return out

    out = dict(env)
    if isinstance(out.get("reference"), dict):
        out["reference"] = strip(out["reference"])
    if isinstance(out.get("disturbances"), list):
        out["disturbances"] = [strip(d) for d in out["disturbances"]]
    return out


def resolved_env(scenario, variant) -> dict:
    """Every ``PoseFollowing-v0`` keyword of a variant with its value (defaults filled in), as JSON data."""
    kw = scenario.env_kwargs(variant)
    raw = env_record(kw)
    try:
        from pf_gym.bench.run.scenario import cached_reference

        cfg = TaskConfig(**{**kw, "reference": cached_reference(kw.get("reference", "spatial"))})
    except (TypeError, ValueError):
        return raw
    out = {}
    for f in dataclasses.fields(TaskConfig):
        if not f.init:
            continue
        if f.name in ("reference", "disturbances"):
            out[f.name] = raw.get(f.name, "spatial" if f.name == "reference" else [])
        elif f.name == "inertia":
            out[f.name] = cfg.inertia.tolist()
        else:
            out[f.name] = plain(getattr(cfg, f.name))
    return out


def resolved_controller(variant) -> dict:
    """The provenance of a variant's controller (:func:`pf_gym.bench.run.controllers.describe`)."""
    return specs.describe(variant.controller, variant.params)


def run_header(sc, provenance: dict, argv=None) -> dict:
    """What identifies a run and re-creates its episodes: provenance, scenario record, source, resolved variants, seeds."""
    resolved = {}
    for v in sc.variants:
        ctrl = provenance.get(v.name)
        if ctrl is None:
            try:
                ctrl = resolved_controller(v)
            except ValueError as e:
                ctrl = {"spec": plain(v.controller), "rerunnable": False, "reason": str(e)}
        resolved[v.name] = {"env": resolved_env(sc, v), "controller": ctrl}
    return {
        "provenance": io.provenance(argv),
        "scenario": scenario_record(sc, provenance),
        "source": sc.source,
        "resolved": resolved,
        "seeds": sc.run.seed_list,
    }
