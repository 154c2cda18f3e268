"""Loading a user's object by name, and the provenance that lets a run be re-created.

This is the one place where pf_gym imports code by name at run time (a
user's controller, reference or disturbance). Two spec forms are accepted,
everywhere a plug-in can be named::

    package.module:attr          an importable module (the current directory is on the path, as with ``python -m``)
    path/to/file.py:attr         a Python file, loaded as a module of its own

``attr`` may be dotted (``Outer.Inner``). Entry points -- names registered by
installed packages in an ``importlib.metadata`` group -- are looked up with
:func:`entry_point`.

Every load also returns the *provenance* of what was loaded: the file, its
sha256 and, for a module that belongs to an installed distribution, that
distribution's name and version; :func:`changed_sources` compares a recorded
provenance with the files as they are now. A file spec is re-executed when its
contents change (so that a re-run in the same process sees the edited file).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.metadata as _md
import importlib.util
import os
import re
import sys
from pathlib import Path

__all__ = ["PluginError", "parse", "load", "entry_point", "entry_point_names", "sha256_of", "changed_sources", "import_path"]


class PluginError(ValueError):
    """A spec that cannot be loaded: the message names the spec and says why."""


def sha256_of(path) -> str | None:
    """Hex sha256 of a file's bytes, or ``None`` when it cannot be read."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def _is_dotted(name: str) -> bool:
    return bool(name) and all(part.isidentifier() for part in name.split("."))


def parse(spec) -> tuple[str, str, str]:
    """``(kind, target, attr)`` of ``"module:attr"`` (kind ``"module"``) or ``"file.py:attr"`` (kind ``"file"``)."""
    if not isinstance(spec, str) or ":" not in spec:
        raise PluginError(f"{spec!r} is not a plug-in spec; expected 'package.module:attr' or 'path/to/file.py:attr'")
    target, _, attr = spec.rpartition(":")
    if not _is_dotted(attr):
        raise PluginError(f"{spec!r}: {attr!r} is not an attribute name (expected 'module:attr' or 'file.py:attr')")
    if target.endswith(".py"):
        return "file", target, attr
    if _is_dotted(target):
        return "module", target, attr
    raise PluginError(f"{spec!r}: {target!r} is neither a module name nor a path to a .py file")


@functools.lru_cache(maxsize=4)
def _packages_distributions(path: tuple) -> dict:
    """``importlib.metadata.packages_distributions()`` for the import path ``path`` (it scans every installed
    package, so it is read once per distinct ``sys.path``)."""
    try:
        return _md.packages_distributions()
    except Exception:  # a broken installation must not stop a run
        return {}


def _distribution_of(module_name: str) -> tuple[str | None, str | None]:
    top = module_name.split(".")[0]
    dists = _packages_distributions(tuple(sys.path)).get(top) or []
    for d in dists:
        try:
            return d, _md.version(d)
        except _md.PackageNotFoundError:
            continue
    return None, None


def module_provenance(module) -> dict:
    """``{"module", "file", "sha256", "distribution", "version"}`` of an imported module."""
    f = getattr(module, "__file__", None)
    dist, ver = _distribution_of(module.__name__)
    return {
        "module": module.__name__,
        "file": None if f is None else os.path.abspath(f),
        "sha256": None if f is None else sha256_of(f),
        "distribution": dist,
        "version": ver,
    }


def _import_module(name: str, spec: str):
    cwd = os.getcwd()
    added = cwd not in sys.path and "" not in sys.path
    if added:
        sys.path.insert(0, cwd)
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        if e.name and (name == e.name or name.startswith(e.name + ".")):
            raise PluginError(f"{spec!r}: no module named {e.name!r} (not installed, and not in the current directory)") from None
        raise PluginError(f"{spec!r}: importing {name!r} failed: {type(e).__name__}: {e}") from None
    except Exception as e:
        raise PluginError(f"{spec!r}: importing {name!r} failed: {type(e).__name__}: {e}") from None
    finally:
        if added and sys.path and sys.path[0] == cwd:
            sys.path.pop(0)


#: file specs already executed: absolute path -> (sha256, module)
_FILES: dict = {}


def _load_file(path: str, spec: str):
    p = Path(path).expanduser()
    if not p.is_file():
        raise PluginError(f"{spec!r}: no file {path!r} (relative paths are taken from the current directory {os.getcwd()!r})")
    p = p.resolve()
    digest = sha256_of(p)
    cached = _FILES.get(str(p))
    if cached is not None and cached[0] == digest:
        return cached[1], str(p), digest
    name = f"pf_gym_plugin_{p.stem}_{hashlib.sha1(str(p).encode()).hexdigest()[:10]}"
    ispec = importlib.util.spec_from_file_location(name, p)
    if ispec is None or ispec.loader is None:
        raise PluginError(f"{spec!r}: {str(p)!r} cannot be loaded as a Python module")
    module = importlib.util.module_from_spec(ispec)
    sys.modules[name] = module  # dataclasses, pickling and typing look the module up by name
    try:
        ispec.loader.exec_module(module)
    except BaseException as e:
        sys.modules.pop(name, None)
        if isinstance(e, KeyboardInterrupt):
            raise
        raise PluginError(f"{spec!r}: executing {str(p)!r} failed: {type(e).__name__}: {e}") from None
    _FILES[str(p)] = (digest, module)
    return module, str(p), digest


def _getattr_path(obj, attr: str, spec: str, where: str):
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise PluginError(f"{spec!r}: {where} has no attribute {attr!r}") from None
    return obj


def load(spec: str) -> tuple[object, dict]:
    """The object named by ``spec`` and its provenance (see the module docstring).

    Provenance: ``{"kind": "file", "path", "sha256"}`` or ``{"kind": "module",
    "module", "file", "sha256", "distribution", "version"}``, each with
    ``"spec"`` and ``"attr"``. Raises :class:`PluginError` (a ``ValueError``)
    naming the spec for a missing file or module, an import that fails or a
    missing attribute.
    """
    kind, target, attr = parse(spec)
    if kind == "file":
        module, path, digest = _load_file(target, spec)
        obj = _getattr_path(module, attr, spec, f"file {path!r}")
        return obj, {"kind": "file", "spec": spec, "path": path, "attr": attr, "sha256": digest}
    module = _import_module(target, spec)
    obj = _getattr_path(module, attr, spec, f"module {target!r}")
    return obj, {"kind": "module", "spec": spec, "attr": attr, **module_provenance(module)}


def _entry_points(group: str) -> dict:
    try:
        eps = _md.entry_points(group=group)
    except Exception:
        return {}
    return {ep.name: ep for ep in eps}


def entry_point_names(group: str) -> list[str]:
    """Names registered in the entry-point ``group`` by the installed distributions."""
    return sorted(_entry_points(group))


#: an entry point's value: ``module[:attr] [extras]``, spaces allowed around ``:`` (the packaging specification's form)
_EP_VALUE = re.compile(r"\s*(?P<module>[A-Za-z_][\w.]*)\s*(?::\s*(?P<attr>[A-Za-z_][\w.]*)\s*)?(?:\[[^\]]*\]\s*)?")


def entry_point_spec(ep, group: str) -> str:
    """The ``module:attr`` spec of entry point ``ep``'s value, as the packaging specification reads it.

    Spaces around ``:`` and a trailing ``[extras]`` are accepted (``"pkg.mod : Ctrl [gpu]"`` is ``pkg.mod:Ctrl``);
    a value that is not ``module:attr`` is a :class:`PluginError` naming the entry point, its distribution and
    how to write it.
    """
    value = str(getattr(ep, "value", ""))
    m = _EP_VALUE.fullmatch(value)
    dist = getattr(getattr(ep, "dist", None), "name", None)
    where = f"entry point {ep.name!r} of group {group!r}" + (f" (distribution {dist!r})" if dist else "")
    if m is None or m["attr"] is None or ".." in value or m["module"].endswith("."):
        raise PluginError(
            f"{where}: malformed value {value!r}; write it as 'package.module:attr', e.g. "
            f'[project.entry-points."{group}"] {ep.name} = "my_package.controllers:MyController"'
        )
    return f"{m['module']}:{m['attr']}"


def entry_point(group: str, name: str) -> tuple[object, dict] | None:
    """The object of entry point ``name`` of ``group`` and its provenance, or ``None`` if no such entry point.

    Provenance: that of :func:`load` of the entry point's ``module:attr`` value,
    with ``"kind": "entry-point"``, ``"name"``, ``"value"`` and the registering
    distribution and its version.
    """
    ep = _entry_points(group).get(name)
    if ep is None:
        return None
    obj, prov = load(entry_point_spec(ep, group))
    dist = getattr(ep, "dist", None)
    prov = {
        **prov,
        "kind": "entry-point",
        "group": group,
        "name": name,
        "value": ep.value,
        "distribution": getattr(dist, "name", None) or prov.get("distribution"),
        "version": getattr(dist, "version", None) or prov.get("version"),
    }
    return obj, prov


def changed_sources(prov: dict) -> list[str]:
    """What differs between a recorded provenance and the files now (``[]`` when nothing did)."""
    out = []
    path = prov.get("path") or prov.get("file")
    recorded = prov.get("sha256")
    if path and recorded:
        now = sha256_of(path)
        if now is None:
            out.append(f"{path} no longer exists (recorded sha256 {recorded[:12]}…)")
        elif now != recorded:
            out.append(f"{path} changed: recorded sha256 {recorded[:12]}…, now {now[:12]}…")
    dist, ver = prov.get("distribution"), prov.get("version")
    if dist and ver:
        try:
            now_ver = _md.version(dist)
        except _md.PackageNotFoundError:
            now_ver = None
        if now_ver != ver:
            out.append(f"distribution {dist} was {ver}, now {now_ver}")
    return out


def import_path(obj) -> str | None:
    """``"module:qualname"`` that imports exactly ``obj`` again, or ``None``.

    For classes and functions, from their ``__module__`` and ``__qualname__``;
    for other objects, a module-level name bound to that very object (an
    object of a file spec is named by its file). Objects of ``__main__`` or
    defined inside a function have none.
    """
    mod_name = getattr(obj, "__module__", None) if isinstance(obj, type) or callable(obj) else None
    qual = getattr(obj, "__qualname__", None)
    candidates = []
    if isinstance(mod_name, str) and isinstance(qual, str) and "<" not in qual:
        candidates.append((mod_name, qual))
    else:
        for name, module in list(sys.modules.items()):
            if module is None or name == "__main__":
                continue
            try:
                for k, v in vars(module).items():
                    if v is obj and not k.startswith("_"):
                        candidates.append((name, k))
                        break
            except Exception:
                continue
            if candidates:
                break
    for mod_name, qual in candidates:
        if mod_name.startswith("pf_gym_plugin_"):  # loaded from a file spec: name the file
            path = next((p for p, (_, m) in _FILES.items() if m.__name__ == mod_name), None)
            return None if path is None else f"{path}:{qual}"
        if mod_name == "__main__":
            return None
        module = sys.modules.get(mod_name)
        if module is None:
            return None
        try:
            found = _getattr_path(module, qual, "", "")
        except PluginError:
            return None
        if found is obj:
            return f"{mod_name}:{qual}"
    return None
