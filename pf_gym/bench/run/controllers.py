"""Controllers from specs: :func:`resolve` for the whole harness, :func:`check` before any episode runs.

=============================  ==========================================================
spec                           controller
=============================  ==========================================================
``pose-following``             :func:`baselines.make` (also ``pose-tracking``, ``decoupled-pd``)
``package.module:attr``        a class, factory or controller object in an importable module
``path/to/file.py:attr``       the same in a Python file
``NAME``                       a name registered by an installed package in the entry-point
                               group ``pf_gym.controllers`` (its value is ``module:attr``)
``sb3:PATH``                   a saved Stable-Baselines3 model acting on the full action
``learned-theta[:PATH]``       a learned θ-policy (PATH omitted: the model shipped with pf_gym)
``residual:PATH``              a learned residual on the base controller its metadata records
=============================  ==========================================================

The controller protocol (also :class:`baselines.base.Controller`): an object
with Stable-Baselines3's ``predict(observation, state=None, episode_start=None,
deterministic=True) -> (action, state)``, optionally ``reset()``, optionally
accepting a batch ``(N, obs_dim)`` (declare ``batched = True`` or ``False`` to
skip the harness's probe). A class or factory is called as ``factory(env,
**params)`` and may read the env's typed plant model with
:func:`pf_gym.envs.plant_of`. Built-ins and plug-ins may declare ``tunable =
{name: (low, high, "log" | "linear") | [choices]}`` (:func:`tunable_of`).

The learned kinds are loaded by :func:`pf_gym.rl.load_controller`
(``stable-baselines3`` is optional: ``pip install pf_gym[rl]``).
"""

from __future__ import annotations

import functools
import inspect
import math
import os
from dataclasses import dataclass

import baselines
from pf_gym import _plugins, rl
from pf_gym.rl.models import require_sb3

LEARNED_KINDS = ("sb3", "learned-theta", "residual")
PLUGIN_KINDS = ("file", "module", "entry-point")
ENTRY_POINT_GROUP = "pf_gym.controllers"


def valid_specs() -> list[str]:
    """The accepted spec forms (and the registered entry-point names), for error messages."""
    forms = sorted(baselines.REGISTRY) + [
        "package.module:attr",
        "path/to/file.py:attr",
        "sb3:PATH",
        "learned-theta[:PATH]",
        "residual:PATH",
    ]
    return forms + [f"{n} (entry point)" for n in _plugins.entry_point_names(ENTRY_POINT_GROUP)]


@dataclass(frozen=True)
class ControllerSpec:
    """A controller spec string, parsed once: ``kind`` and ``argument`` (see the module docstring).

    Kinds: ``"baseline"`` (argument: the name), ``"sb3"`` (the model's path),
    ``"learned-theta"`` (the path or ``None``: the shipped model), ``"file"`` and
    ``"module"`` (the whole spec, ``target:attr``), ``"entry-point"`` (the name).
    :meth:`parse` caches by string, so a spec met again anywhere in a run is not
    parsed again. Loading what it names (:meth:`load`) imports code, and is done
    where the harness needs the target.
    """

    spec: str
    kind: str
    argument: str | None

    @staticmethod
    def parse(spec) -> "ControllerSpec":
        """The parsed ``spec`` (a ``ControllerSpec`` is returned as it is); ``ValueError`` listing the valid forms."""
        if isinstance(spec, ControllerSpec):
            return spec
        if not isinstance(spec, str):
            raise ValueError(f"controller spec must be a string, got {type(spec).__name__} {spec!r}; valid: {valid_specs()}")
        return _parse_cached(spec)

    @property
    def learned(self) -> bool:
        """Whether the spec names a saved model (loaded by :func:`pf_gym.rl.load_controller`)."""
        return self.kind in LEARNED_KINDS

    def load(self) -> tuple[object, dict]:
        """What the spec names and its provenance (:func:`load_target`)."""
        return load_target(self.spec)

    def __str__(self) -> str:
        return self.spec


@functools.lru_cache(maxsize=1024)
def _parse_cached(spec: str) -> ControllerSpec:
    return ControllerSpec(spec, *_parse(spec))


def parse_spec(spec) -> tuple[str, str | None]:
    """``(kind, argument)`` of a spec string (:meth:`ControllerSpec.parse`), without importing anything but
    entry-point metadata. An unknown spec is a ``ValueError`` listing the valid forms."""
    p = ControllerSpec.parse(spec)
    return p.kind, p.argument


def _parse(spec: str) -> tuple[str, str | None]:
    """The one parser of spec strings (through :meth:`ControllerSpec.parse`, which caches it)."""
    if spec in baselines.REGISTRY:
        return "baseline", spec
    kind, sep, arg = spec.partition(":")
    if kind == "learned-theta":
        return kind, (arg or None)
    if kind in ("sb3", "residual"):
        if sep and arg:
            return kind, arg
        raise ValueError(f"controller {spec!r}: {kind} needs the path of a saved model ({kind}:PATH)")
    if sep:
        try:
            pkind, _, _ = _plugins.parse(spec)
        except _plugins.PluginError as e:
            raise ValueError(f"unknown controller {spec!r} ({e}); valid: {valid_specs()}") from None
        return pkind, spec
    if spec in _plugins.entry_point_names(ENTRY_POINT_GROUP):
        return "entry-point", spec
    raise ValueError(f"unknown controller {spec!r}; valid: {valid_specs()}")


def is_spec(spec) -> bool:
    """Whether ``spec`` is a string the harness can re-create a controller from (not an object from Python)."""
    return isinstance(spec, str)


def check_controller(controller) -> None:
    """A spec string, or from Python a controller object (with ``predict``) or a class / factory; else ``ValueError``."""
    if isinstance(controller, str):
        parse_spec(controller)
    elif not (callable(getattr(controller, "predict", None)) or callable(controller)):
        raise ValueError(f"controller must be a spec string, an object with predict() or a class/factory, got {controller!r}")


def absolute(spec: str) -> str:
    """``spec`` with a relative file or model path made absolute (for other processes, whose directory may differ,
    and for the files that record it: ``tuned.json``, ``results.json``). ``sb3:PATH``, ``learned-theta:PATH`` and
    ``residual:PATH`` keep their kind."""
    if isinstance(spec, str):
        kind, sep, arg = spec.partition(":")
        if sep and kind in LEARNED_KINDS and arg:
            return f"{kind}:{os.path.abspath(os.path.expanduser(arg))}"
    try:
        kind, target, attr = _plugins.parse(spec)
    except _plugins.PluginError:
        return spec
    return f"{os.path.abspath(target)}:{attr}" if kind == "file" else spec


def _learned_path(kind, arg):
    if arg is None:
        return rl.shipped_model_path()
    return arg if os.path.isfile(arg) or not os.path.isfile(arg + ".zip") else arg + ".zip"


def load_target(spec: str) -> tuple[object, dict]:
    """What a spec names -- a baseline class, a plug-in's attribute (``None`` for the learned kinds) -- and its provenance."""
    kind, arg = parse_spec(spec)
    if kind == "baseline":
        cls = baselines.REGISTRY[arg]
        return cls, {"kind": "baseline", "spec": spec, **_plugins.module_provenance(inspect.getmodule(cls))}
    if kind in LEARNED_KINDS:
        path = os.path.abspath(_learned_path(kind, arg))
        return None, {"kind": kind, "spec": spec, "path": path, "sha256": _plugins.sha256_of(path)}
    if kind == "entry-point":
        found = _plugins.entry_point(ENTRY_POINT_GROUP, arg)
        if found is None:
            raise ValueError(f"no entry point {arg!r} in group {ENTRY_POINT_GROUP!r}")
        return found
    return _plugins.load(spec)


def _signature(target):
    try:
        return inspect.signature(target)
    except (TypeError, ValueError):
        return None


def accepted_params(target) -> tuple[dict, bool]:
    """``({name: default or inspect.Parameter.empty}, takes **kwargs)`` of ``factory(env, **params)``."""
    sig = _signature(target)
    if sig is None:
        return {}, True
    params = list(sig.parameters.values())
    out, var = {}, False
    for i, p in enumerate(params):
        if p.kind is p.VAR_KEYWORD:
            var = True
        elif p.kind is p.VAR_POSITIONAL or (i == 0 and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)):
            continue  # the env
        elif p.kind is not p.POSITIONAL_ONLY:
            out[p.name] = p.default
    return out, var


def _is_controller_object(x) -> bool:
    return not isinstance(x, (type, str)) and callable(getattr(x, "predict", None))


def is_object(controller) -> bool:
    """Whether ``controller`` is a controller object given from Python (used as it is; not a spec, class or factory)."""
    return _is_controller_object(controller)


def instantiate(target, env, params: dict, spec: str = "controller"):
    """``target`` as a controller for ``env``: an object with ``predict`` as it is, else ``target(env, **params)``.

    Unknown parameters (when the signature tells), a factory that raises and a
    result without ``predict`` are ``ValueError`` naming ``spec``.
    """
    if _is_controller_object(target):
        if params:
            raise ValueError(f"{spec}: is a controller object; it takes no params, got {sorted(params)}")
        return target
    if not callable(target):
        raise ValueError(f"{spec}: {target!r} is neither a controller (an object with predict) nor a class or factory")
    accepted, var = accepted_params(target)
    unknown = sorted(set(params) - set(accepted))
    if unknown and not var:
        raise ValueError(f"{spec}: unknown parameter(s) {unknown}; accepted: {sorted(accepted)}")
    try:
        ctrl = target(env, **params)
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as e:
        raise ValueError(f"{spec}: constructing the controller failed: {type(e).__name__}: {e}") from None
    if not callable(getattr(ctrl, "predict", None)):
        raise ValueError(f"{spec}: {getattr(target, '__name__', target)!r}(env, ...) returned {ctrl!r}, which has no predict()")
    return ctrl


def resolve(spec, env, **params):
    """The controller for ``spec`` in ``env`` (see the module docstring).

    ``spec`` may also be, from Python, a controller object (used as it is; no
    params) or a class / factory (called ``factory(env, **params)``). Raises
    ``ValueError`` naming the spec for an unknown or unloadable spec, unknown
    parameters, and when the learned-model support is not available.
    """
    if not isinstance(spec, str):
        check_controller(spec)
        return instantiate(spec, env, params, f"controller {spec!r}")
    kind, arg = parse_spec(spec)
    if kind == "baseline":
        return baselines.make(arg, env, **params)
    if kind in LEARNED_KINDS:
        if params:
            raise ValueError(f"controller {spec!r} takes no params, got {sorted(params)}")
        try:
            return rl.load_controller(kind, arg, env, resolve=resolve)
        except ImportError as e:
            raise ValueError(f"controller {spec!r} needs stable-baselines3 (pip install 'pf_gym[rl]'): {e}") from None
        except FileNotFoundError as e:
            raise ValueError(f"controller {spec!r}: {e}") from None
    target, _ = load_target(spec)
    return instantiate(target, env, params, f"controller {spec!r}")


def jsonable_param(v):
    """A parameter value as JSON data (numbers, strings, booleans, None, lists, tables), else its ``repr``."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, (int, float)):
        return v if math.isfinite(v) else repr(v)
    if isinstance(v, (list, tuple)):
        return [jsonable_param(x) for x in v]
    if isinstance(v, dict):
        return {str(k): jsonable_param(x) for k, x in v.items()}
    if hasattr(v, "tolist"):
        return jsonable_param(v.tolist())
    return repr(v)


def resolved_params(target, params: dict) -> dict:
    """The factory's keyword defaults updated by ``params`` (JSON data; non-JSON values as their ``repr``)."""
    accepted, _ = accepted_params(target) if target is not None and not _is_controller_object(target) else ({}, False)
    out = {k: d for k, d in accepted.items() if d is not inspect.Parameter.empty}
    out.update(params)
    return {k: jsonable_param(v) for k, v in out.items()}


def describe(controller, params: dict | None = None) -> dict:
    """Provenance of a controller: ``{"spec", "kind", "params", "source", "rerunnable"[, "reason"]}``.

    A spec string records its loaded file or module (sha256, distribution and
    version). A class or function from Python with an import path is recorded
    under that path as a module spec; any other object is recorded as not
    re-runnable, with the reason.
    """
    params = dict(params or {})
    if not isinstance(controller, str):
        path = (
            _plugins.import_path(controller) if (isinstance(controller, type) or not _is_controller_object(controller)) else None
        )
        if path is None:
            what = f"{type(controller).__module__}.{type(controller).__qualname__}"
            return {
                "spec": None,
                "kind": "object",
                "object": what if _is_controller_object(controller) else repr(controller),
                "params": {k: jsonable_param(v) for k, v in params.items()},
                "rerunnable": False,
                "reason": f"a controller object ({what}) passed from Python without a spec cannot be re-created; "
                "name it by a spec (package.module:attr, path/to/file.py:attr or an entry point) to make the run re-runnable",
            }
        controller = path
    target, source = load_target(controller)
    kind = source.pop("kind")
    source.pop("spec", None)
    return {"spec": controller, "kind": kind, "params": resolved_params(target, params), "source": source, "rerunnable": True}


def check(controller, env, params: dict | None = None) -> dict:
    """Validate a controller before any episode: load it, construct it once for ``env``, check ``predict``.

    Returns :func:`describe`'s provenance. For the learned kinds the model is
    loaded and its controller built (Stable-Baselines3 must be present; a
    damaged file, missing metadata or a model of the other kind fail here).
    Raises ``ValueError`` naming the spec.
    """
    params = dict(params or {})
    if isinstance(controller, str):
        kind, arg = parse_spec(controller)
        if kind in LEARNED_KINDS:
            if params:
                raise ValueError(f"controller {controller!r} takes no params, got {sorted(params)}")
            path = _learned_path(kind, arg)
            if not os.path.isfile(path):
                raise ValueError(f"controller {controller!r}: no saved model at {path!r}")
            try:
                require_sb3()
            except ImportError as e:
                raise ValueError(f"controller {controller!r} needs stable-baselines3 (pip install 'pf_gym[rl]'): {e}") from None
            try:  # loaded and built once, so that a damaged or wrong model fails here, not in every episode
                rl.load_controller(kind, path, env, resolve=resolve)
            except (ValueError, FileNotFoundError) as e:
                raise ValueError(f"controller {controller!r}: {e}") from None
            except Exception as e:  # noqa: BLE001
                raise ValueError(
                    f"controller {controller!r}: the model at {path!r} cannot be used: {type(e).__name__}: {e}"
                ) from None
            return describe(controller, params)
    try:
        resolve(controller, env, **params)
    except TypeError as e:
        raise ValueError(str(e)) from None
    return describe(controller, params)


def tunable_of(controller) -> dict:
    """The declared search space ``tunable`` of a controller (spec, class or object), validated; ``{}`` if none.

    Each entry is ``name: (low, high, "log" | "linear")`` (``low < high``, both
    finite, ``low > 0`` for ``"log"``) or a non-empty list of choices, and
    ``name`` must be a parameter of its factory. ``ValueError`` names the bad entry.
    """
    target = load_target(controller)[0] if isinstance(controller, str) else controller
    space = getattr(target, "tunable", None)
    if space is None:
        return {}
    where = f"{controller!r}: tunable"
    if not isinstance(space, dict):
        raise ValueError(f"{where} must be a dict {{name: (low, high, 'log'|'linear') or [choices]}}, got {space!r}")
    accepted, var = accepted_params(target) if not _is_controller_object(target) else ({}, True)
    out = {}
    for name, dom in space.items():
        if not isinstance(name, str) or (not var and name not in accepted):
            raise ValueError(f"{where}: {name!r} is not a parameter of the controller; accepted: {sorted(accepted)}")
        if isinstance(dom, list):
            if not dom:
                raise ValueError(f"{where}[{name!r}]: a list of choices must not be empty")
            out[name] = list(dom)
            continue
        ok = isinstance(dom, tuple) and len(dom) == 3 and dom[2] in ("log", "linear")
        lo, hi = (dom[0], dom[1]) if ok else (None, None)
        ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in (lo, hi))
        ok = ok and lo < hi and (dom[2] == "linear" or lo > 0)
        if not ok:
            raise ValueError(
                f"{where}[{name!r}] must be (low, high, 'log'|'linear') with low < high (low > 0 for log) or a list, got {dom!r}"
            )
        out[name] = (float(lo), float(hi), dom[2])
    return out


def profile_of(controller):
    """The velocity profile (a :class:`baselines.Profile`) a controller follows, or ``None`` (pose-tracking, plug-ins)."""
    p = getattr(controller, "profile", None)
    return p if isinstance(p, baselines.Profile) else None


def make_controller(spec, env, **params):
    """The controller ``spec`` names, built for ``env`` with ``params``: the one factory for every kind.

    ``spec`` is a built-in name (``"pose-following"``; :func:`baselines.make`), ``"package.module:attr"``,
    ``"path/to/file.py:attr"``, an entry-point name, ``"sb3:PATH"``, ``"learned-theta[:PATH]"`` (a
    :class:`ControllerSpec` too), or from Python a controller object (used as it is) or a class / factory
    (called ``factory(env, **params)``). Raises ``ValueError`` naming the spec for anything it cannot build::

        import gymnasium as gym, pf_gym
        env = gym.make("pf_gym/PoseFollowing-v0")
        ctrl = pf_gym.make_controller("learned-theta", env)
        action, _ = ctrl.predict(env.reset(seed=0)[0])
    """
    return resolve(spec, env, **params)
