"""Compiled (numba) scalar algebra shared by the per-step kernels.

The public, broadcasting algebra lives in :mod:`pf_gym.algebra.quat` and
:mod:`pf_gym.algebra.dq`; the kernels of the simulator and of the controllers need the
same operations on one body at a time without allocating, so they use these
tuple-valued versions (``tests/algebra/test_kernels.py`` checks them against the public
ones). Quaternions are 4-tuples ``(w, x, y, z)``, vectors 3-tuples; a dual
quaternion is a pair ``(r, d)`` of 4-tuples; a dual *vector* ``[0, a | 0, b]``
is a pair ``(a, b)`` of 3-tuples.

Every kernel is compiled lazily on first use and cached on disk
(``cache=True``) in a per-user folder keyed by the package version and the
hash of its sources (:mod:`pf_gym._cache`), so ``import pf_gym`` stays light
and clones of the same sources share their compiled kernels.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time

import numba as nb
from numba import typeof
from numba.core import event as ev
from numba.core.typing.typeof import Purpose

from pf_gym import _cache

_cache.install()  # before the first kernel is decorated: cached per user, keyed by the package's sources
NJIT = dict(cache=True, nogil=True, error_model="numpy")
#: for kernels that allocate nothing: no reference counting of the arrays they take and index (numba
#: counts every array argument and view with an atomic operation; in a per-body kernel that is about
#: half the time). Callers allocate; such a kernel takes its scratch arrays as arguments.
NJIT_NORC = dict(NJIT, _nrt=False)
#: the small tuple operations below: each compiled once per argument types and called, not inlined into every
#: caller by numba (which types and lowers an inlined body again at each call site: most of the compile time
#: of the big kernels); LLVM still inlines them where it pays. No reference counting (they touch no arrays but
#: ``matvec``'s, which only reads).
HELPER = NJIT_NORC


@nb.njit(**HELPER)
def vadd(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@nb.njit(**HELPER)
def vsub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@nb.njit(**HELPER)
def vscale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@nb.njit(**HELPER)
def vdot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@nb.njit(**HELPER)
def vcross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@nb.njit(**HELPER)
def vnorm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@nb.njit(**HELPER)
def matvec(m, v):
    """``m @ v`` for a 3×3 array ``m``."""
    return (
        m[0, 0] * v[0] + m[0, 1] * v[1] + m[0, 2] * v[2],
        m[1, 0] * v[0] + m[1, 1] * v[1] + m[1, 2] * v[2],
        m[2, 0] * v[0] + m[2, 1] * v[1] + m[2, 2] * v[2],
    )


@nb.njit(**HELPER)
def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@nb.njit(**HELPER)
def qconj(q):
    return (q[0], -q[1], -q[2], -q[3])


@nb.njit(**HELPER)
def qrot(q, v):
    """``R(q) v`` for unit ``q``."""
    u = (q[1], q[2], q[3])
    t = vscale(2.0, vcross(u, v))
    return vadd(vadd(v, vscale(q[0], t)), vcross(u, t))


@nb.njit(**HELPER)
def qrot_inv(q, v):
    """``R(q)ᵀ v`` for unit ``q``."""
    return qrot(qconj(q), v)


@nb.njit(**HELPER)
def qlog(q):
    """Vector part ``½ φ n`` of the log of unit ``q`` (as :func:`pf_gym.algebra.quat.log`)."""
    s = math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if s < 1e-8 and q[0] > 0.0:
        ratio = 1.0 / q[0]
    elif s == 0.0:
        ratio = 0.0  # q = -1: a rotation of 2π, axis undefined
    else:
        ratio = math.atan2(s, q[0]) / s
    return (ratio * q[1], ratio * q[2], ratio * q[3])


@nb.njit(**HELPER)
def qpure_mul(v, q):
    """``[0, v] ∘ q``."""
    return qmul((0.0, v[0], v[1], v[2]), q)


@nb.njit(**HELPER)
def dq_from_pose(p, q):
    """``q + ε ½ [0, p] ∘ q`` (eq. 13a)."""
    d = qpure_mul(p, q)
    return q, (0.5 * d[0], 0.5 * d[1], 0.5 * d[2], 0.5 * d[3])


@nb.njit(**HELPER)
def dq_mul(ar, ad, br, bd):
    r = qmul(ar, br)
    d1 = qmul(ar, bd)
    d2 = qmul(ad, br)
    return r, (d1[0] + d2[0], d1[1] + d2[1], d1[2] + d2[2], d1[3] + d2[3])


@nb.njit(**HELPER)
def dq_translation(r, d):
    """``p = 2 vec(d ∘ r*)``."""
    t = qmul(d, qconj(r))
    return (2.0 * t[1], 2.0 * t[2], 2.0 * t[3])


@nb.njit(**HELPER)
def dv_Ad(r, d, a, b):
    """Adjoint of a unit dual quaternion ``(r, d)`` on the dual vector ``(a, b)``.

    ``q̂ ∘ [0,a | 0,b] ∘ q̂* = [0, R a | 0, R b + p × R a]`` with ``p`` the
    translation of ``q̂`` and ``R = R(r)``.
    """
    ra = qrot(r, a)
    p = dq_translation(r, d)
    return ra, vadd(qrot(r, b), vcross(p, ra))


@nb.njit(**HELPER)
def dv_cross(a1, b1, a2, b2):
    """Dual cross product ``(a1, b1) × (a2, b2) = (a1×a2, a1×b2 + b1×a2)``."""
    return vcross(a1, a2), vadd(vcross(a1, b2), vcross(b1, a2))


@nb.njit(**HELPER)
def perp_sq(d, t):
    """``‖d − (d·t̂) t̂‖²``, the squared part of ``d`` orthogonal to the direction ``t`` (≥ 0)."""
    w = vsub(d, vscale(vdot(d, t) / vdot(t, t), t))
    return vdot(w, w)


@nb.njit(**NJIT)
def perp_sq_rows(d, t, out):
    """:func:`perp_sq` of each row of ``d`` and ``t`` (both ``(N, 3)``) into ``out`` (``(N,)``)."""
    for i in range(d.shape[0]):
        out[i] = perp_sq((d[i, 0], d[i, 1], d[i, 2]), (t[i, 0], t[i, 1], t[i, 2]))


# --- calling a compiled function without numba's dispatch ------------------------------------------
def specialisation(dispatcher, *args):
    """The compiled code ``dispatcher`` runs for arguments of the numba types of ``args`` (compiled, or loaded from
    the cache, if it is not yet), as a callable that skips numba's dispatch: the typing of every argument at every
    call, about 1 µs from Python when a structure or a record is among them (most of a single body's step). It is
    the same machine code, so the same numbers.

    The caller passes arguments of exactly these types at every call (its own arrays, or arrays it has checked):
    the compiled code checks only the item size of an array, and would read one with another number of dimensions
    as garbage.
    """
    return dispatcher.compile(tuple(dispatcher.typeof_pyval(a) for a in args))


# --- compiling with progress ------------------------------------------------------------------------
_announced = False  # "compiling kernels (first run only)…" is printed once per process


def _label(dispatcher) -> str:
    f = dispatcher.py_func
    return f"{str(f.__module__).rsplit('.', 1)[-1]}.{f.__qualname__}"


def announce_compiling(file=None) -> None:
    """Print ``compiling kernels (first run only)…`` to ``file`` (default stderr), once per process."""
    global _announced
    out = sys.stderr if file is None else file
    if not _announced:
        _announced = True
        print("compiling kernels (first run only)…", file=out, flush=True)


def _cached(dispatcher, sig) -> bool:
    """Whether ``dispatcher`` has ``sig`` compiled in this process or in its on-disk cache (``False`` when unsure)."""
    if tuple(sig) in dispatcher.overloads:
        return True
    try:
        cache = dispatcher._cache
        key = cache._index_key(tuple(sig), dispatcher.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # noqa: BLE001 - another numba or no cache: compile and see
        return False


def precompile(jobs, *, progress: bool = True, file=None) -> int:
    """Compile (or load from the cache) each ``(dispatcher, args)`` of ``jobs`` for the types of ``args``.

    ``args`` are example arguments of a call: their numba types are the
    signature, nothing is run. When some are not cached, prints
    ``compiling kernels (first run only)…`` (once per process) and one line
    ``  [k/n] module.kernel  s`` per kernel compiled (CPU seconds) to ``file``
    (default stderr); nothing with ``progress`` off. Returns how many were compiled.
    """
    out = sys.stderr if file is None else file
    sigs, todo = [], []
    for disp, args in jobs:
        sig = tuple(typeof(a, Purpose.argument) for a in args)
        if (disp, sig) not in sigs:
            sigs.append((disp, sig))
            if not _cached(disp, sig):
                todo.append((disp, sig))
    for disp, sig in sigs:  # the cached ones are loaded now (fast), so that a call finds them
        if (disp, sig) not in todo:
            disp.compile(sig)
    if todo and progress:
        announce_compiling(out)
    for k, (disp, sig) in enumerate(todo, 1):
        t0 = time.process_time()
        disp.compile(sig)
        if progress:
            print(f"  [{k}/{len(todo)}] {_label(disp)}  {time.process_time() - t0:.1f} s", file=out, flush=True)
    return len(todo)


class _Progress(ev.Listener):
    """Prints each kernel of the package compiled outside :func:`precompile` (the top-level ones, not their callees)."""

    def __init__(self, out):
        self.out = out
        self.depth = 0
        self.count = 0
        self.t0 = 0.0

    def on_start(self, event):
        if self.depth == 0:
            self.t0 = time.process_time()
        self.depth += 1

    def on_end(self, event):
        self.depth -= 1
        disp = event.data.get("dispatcher")
        impl = getattr(getattr(disp, "_cache", None), "_impl", None)
        if self.depth == 0 and isinstance(getattr(impl, "locator", None), _cache.SourceHashLocator):
            announce_compiling(self.out)
            self.count += 1
            print(f"  [+{self.count}] {_label(disp)}  {time.process_time() - self.t0:.1f} s", file=self.out, flush=True)


@contextlib.contextmanager
def compile_progress(*, progress: bool = True, file=None):
    """Within the block, one line per cached kernel that numba compiles (after the header of :func:`precompile`)."""
    if not progress:
        yield
        return
    with ev.install_listener("numba:compile", _Progress(sys.stderr if file is None else file)):
        yield


# --------------------------------------------------------------------------- the compile target
def _cpuinfo() -> tuple[str, list]:
    """The CPU's model name and flags from ``/proc/cpuinfo`` (the platform's processor name where it is absent)."""
    import platform

    cpu, flags = platform.processor() or platform.machine(), []
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name") and cpu in ("", platform.machine(), platform.processor()):
                    cpu = line.split(":", 1)[1].strip()
                elif line.startswith("flags") and not flags:
                    flags = line.split(":", 1)[1].split()
    except OSError:
        pass
    return cpu, flags


def host_cpu() -> dict:
    """``{"cpu", "llvm_cpu"}``: the CPU's model, and the CPU type numba compiles the kernels for (``None`` if
    llvmlite cannot tell): kernels built for another CPU type may round differently. What every result records."""
    try:
        import llvmlite.binding as ll

        target = ll.get_host_cpu_name()
    except Exception:  # noqa: BLE001 - informative only
        target = None
    return {"cpu": _cpuinfo()[0], "llvm_cpu": target}


def machine_info() -> dict:
    """The CPU a result was computed on: its model, the instruction set the compiled kernels are built for, the cores.

    ``llvm_cpu`` and ``llvm_features`` are what numba compiles for (its host
    target): kernels built on another CPU type may round differently.
    """
    import os
    import platform

    cpu, flags = _cpuinfo()
    out = {"cpu": cpu, "machine": platform.machine(), "cpu_flags": " ".join(flags), "nproc": os.cpu_count()}
    try:
        import llvmlite
        import llvmlite.binding as ll
        import numba

        feats = ll.get_host_cpu_features()
        out.update(
            numba=numba.__version__,
            llvmlite=llvmlite.__version__,
            llvm_cpu=ll.get_host_cpu_name(),
            llvm_features=" ".join(sorted(k for k, on in feats.items() if on)),
        )
    except Exception as e:  # noqa: BLE001 - informative only
        out["llvm_error"] = f"{type(e).__name__}: {e}"
    return out
