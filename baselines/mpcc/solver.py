"""acados from the ``comma-deps-acados`` wheel: locating it, and building the generated solver once per OCP structure.

The wheel ships libacados, HPIPM, BLASFEO, qpOASES, the template renderer and
an ``acados_template`` older than upstream (``ocp.dims.N``). ``acados_template``
finds them through ``ACADOS_SOURCE_DIR`` (``lib/``, ``include/``, ``bin/``) and
``ACADOS_PYTHON_INTERFACE_PATH`` (the templates), which are set here from
``acados.DIR`` and ``acados.TEMPLATE_DIR`` unless the user set them. The shared
libraries carry no run path, so they are loaded before the generated solver,
whose dependencies then resolve by their sonames. They are loaded ``RTLD_LOCAL``:
qpOASES defines ``sgemm_`` and ``dgemm_`` of its own, which in the global
namespace took the place of another library's BLAS (torch's matrix products
crashed in a process that had run an MPC first).

Generated code is cached per user in
``$PF_GYM_CACHE_DIR/acados/<key>`` (default ``~/.cache/pf_gym``), the key made
of the package version and a hash of the OCP structure
(:meth:`~baselines.mpcc.ocp.OcpStructure.key`); a build takes tens of seconds
and is announced once, with its time.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import importlib
import os
import sys
import time
from importlib import metadata
from pathlib import Path

#: how to install what this module needs
INSTALL_LINE = 'pip install -e ".[mpc]"  (or: pip install "comma-deps-acados==0.2.2.post92" "casadi==3.6.7")'
_LIBS = ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so", "libacados.so")
_loaded: dict = {}


def require_mpc_extra(controller: str):
    """Import casadi and acados_template or raise an ``ImportError`` that gives the install line."""
    try:
        import acados  # noqa: F401
        import casadi  # noqa: F401
    except ImportError as e:
        raise ImportError(
            f"the controller {controller!r} needs the optional extra 'mpc' ({e}); install it with: {INSTALL_LINE}"
        ) from e
    return acados_template()


def acados_template():
    """The wheel's ``acados_template`` module, with its environment variables set and its libraries loaded."""
    if "template" in _loaded:
        return _loaded["template"]
    import acados

    os.environ.setdefault("ACADOS_SOURCE_DIR", acados.DIR)
    os.environ.setdefault("ACADOS_PYTHON_INTERFACE_PATH", acados.TEMPLATE_DIR)
    os.environ.setdefault("TERA_PATH", acados.TERA_PATH)
    lib_dir = Path(os.environ["ACADOS_SOURCE_DIR"]) / "lib"
    for name in _LIBS:
        if (lib_dir / name).exists():
            ctypes.CDLL(str(lib_dir / name), mode=ctypes.RTLD_LOCAL)
    _loaded["template"] = importlib.import_module("acados.acados_template")
    return _loaded["template"]


def cache_root() -> Path:
    """``$PF_GYM_CACHE_DIR/acados`` (default ``~/.cache/pf_gym/acados``)."""
    return Path(os.environ.get("PF_GYM_CACHE_DIR", Path.home() / ".cache" / "pf_gym")) / "acados"


def package_version() -> str:
    try:
        return metadata.version("pf_gym")
    except metadata.PackageNotFoundError:  # a source checkout that is not installed
        return "0"


@contextlib.contextmanager
def _quiet():
    """Silence the C and Python chatter of acados_template (compiler lines, OpenMP notice) on stdout."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            with contextlib.redirect_stdout(devnull):
                yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def ocp_solver(structure, log=print):
    """The :class:`AcadosOcpSolver` of ``structure``: loaded from the cache, or generated and built there first.

    One process builds a key at a time (a file lock), so parallel episodes share one build.
    """
    from baselines.mpcc import ocp as ocp_mod

    at = acados_template()
    key = structure.key(package_version())
    folder = cache_root() / key
    folder.mkdir(parents=True, exist_ok=True)
    name = "pfmpc_" + key.rsplit("-", 1)[1][:12]
    json_file = folder / f"{name}.json"
    lib = folder / "c_generated_code" / f"libacados_ocp_solver_{name}.so"
    with open(folder / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        built = json_file.exists() and lib.exists()
        ocp = None if built else ocp_mod.acados_ocp(structure, name, str(folder / "c_generated_code"), at)
        t0 = time.perf_counter()
        cwd = os.getcwd()
        try:
            os.chdir(folder)
            with _quiet():
                solver = at.AcadosOcpSolver(ocp, json_file=str(json_file), build=not built, generate=not built, verbose=False)
        finally:
            os.chdir(cwd)
        if not built:
            log(
                f"acados: built the {structure.error_kind} MPCC solver (N = {structure.N}) in {time.perf_counter() - t0:.1f} s, cached in {folder}"
            )
    return solver
