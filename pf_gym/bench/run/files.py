"""Result files: atomic writes, CSV / JSON / Markdown / trajectories, the run's provenance, its output folder.

Every file is written to a temporary name in its folder and renamed over the
final one, so a reader never sees half a file; files are created with the
permissions of the process's umask (as ``open`` would), not ``0600``.

An output folder belongs to one run (:func:`claim_out_dir`,
:func:`default_out_dir`): a run creates its folder, or takes an empty one,
and marks it with :data:`MARKER` (``.pf-gym-run.json``: command line, process,
start time, then the end state and exit status, see :func:`finish_out_dir`).
A folder that is not empty is refused, unless ``force`` and it is a pf-gym
results folder no running pf-gym uses: then its previous contents are
deleted first. So the files of a folder never mix two runs.
"""

from __future__ import annotations

import csv
import datetime as _dt
import io
import json
import math
import os
import platform
import secrets
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np

#: row fields kept out of results.csv (they stay in results.json)
CSV_EXCLUDE = ("traceback",)


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to a temporary file next to ``path``, then rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:  # mode 0o666 & ~umask, as open() gives (tempfile.mkstemp would give 0o600)
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
            break
        except FileExistsError:
            continue
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError) and not e.filename:  # a failed write (full disk, …) names the file meant, not the temporary
            raise OSError(e.errno, e.strerror, str(path)) from e
        raise
    return path


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def jsonable(x):
    """Plain JSON data: numpy scalars/arrays to Python, NaN/inf to ``None``, any other object to its ``repr``."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if x is None or isinstance(x, str):
        return x
    return repr(x)  # a user's object: its description, never a crash


def write_json(path, obj) -> Path:
    return atomic_write_text(path, json.dumps(jsonable(obj), indent=2, ensure_ascii=False) + "\n")


def write_csv(path, rows: list) -> Path:
    """One line per row; columns = the union of the rows' keys in first-seen order."""
    cols: list = []
    for r in rows:
        for k in r:
            if k not in cols and k not in CSV_EXCLUDE:
                cols.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    return atomic_write_text(path, buf.getvalue())


def write_trajectories(path, trajectories: dict) -> Path:
    """``trajectories.npz``: array ``ep{index}_{column}`` for every recorded episode and column."""
    arrays = {
        f"ep{i}_{k}": np.asarray(v) for i, tr in trajectories.items() for k, v in tr.items() if k not in ("theta", "theta_dot")
    }
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def git_commit() -> str | None:
    """``git rev-parse HEAD`` of the checkout pf_gym runs from, or ``None`` (not a checkout, no git)."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else None


def provenance(argv=None) -> dict:
    """Versions, commit, platform, CPU (and the CPU type the kernels are compiled for), time and command line, stored
    with every result."""
    import numba

    from pf_gym import __version__
    from pf_gym.algebra.compiled import host_cpu

    return {
        "pf_gym_version": __version__,
        "git_commit": git_commit(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "numba": numba.__version__,
        "platform": platform.platform(),
        **host_cpu(),  # cpu, and llvm_cpu: what the compiled kernels are built for (another CPU type may round differently)
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "argv": list(sys.argv if argv is None else argv),
    }


# --------------------------------------------------------------------------- output folders
#: the file that marks a folder as one pf-gym run's (see the module docstring)
MARKER = ".pf-gym-run.json"


class OutDirError(ValueError):
    """An output folder that cannot be used (the message says why and what to do)."""


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


def _why(e: OSError) -> str:
    return e.strerror or type(e).__name__


def _alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, ValueError, TypeError, OverflowError):
        return True
    return True


def read_marker(path) -> dict | None:
    """The :data:`MARKER` of folder ``path`` (``{}`` if unreadable), ``None`` if it has none."""
    m = Path(path) / MARKER
    if not m.is_file():
        return None
    try:
        d = json.loads(m.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return d if isinstance(d, dict) else {}


def _in_use(marker: dict) -> bool:
    return marker.get("state") == "running" and marker.get("host") == socket.gethostname() and _alive(marker.get("pid"))


def _write_marker(path: Path, doc: dict, exclusive: bool) -> None:
    if exclusive:
        fd = os.open(path / MARKER, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(json.dumps(doc, indent=2) + "\n")
    else:
        atomic_write_text(path / MARKER, json.dumps(doc, indent=2) + "\n")


def claim_out_dir(path, *, force: bool = False, argv=None, created: bool = False) -> Path:
    """Make ``path`` this run's output folder (see the module docstring); ``OutDirError`` says why it cannot be.

    Checked and created before any episode runs: a path that is a file or lies
    below one, a folder that cannot be created or written (permissions, a
    read-only file system), a folder that is not empty (without ``force``, or
    not a pf-gym results folder, or one a running pf-gym uses).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutDirError(f"{str(path)!r} is a file, not a folder; give a folder to write the results in")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise OutDirError(f"{str(path)!r} lies below {str(parent)!r}, which is a file, not a folder")
    made = not path.exists()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutDirError(f"cannot create the folder {str(path)!r}: {_why(e)}") from None
    try:
        entries = sorted(p.name for p in path.iterdir())
    except OSError as e:
        raise OutDirError(f"cannot read the folder {str(path)!r}: {_why(e)}") from None
    marker = read_marker(path) if entries else None
    if marker is not None and _in_use(marker):
        raise OutDirError(f"{str(path)!r} is in use by a running pf-gym (process {marker.get('pid')}); choose another folder")
    try:
        if entries == [MARKER]:  # claimed by a run that ended before writing anything
            entries = []
            (path / MARKER).unlink(missing_ok=True)
    except OSError as e:
        raise OutDirError(f"cannot write in the folder {str(path)!r}: {_why(e)}") from None
    if entries:
        shown = ", ".join(entries[:5]) + (", …" if len(entries) > 5 else "")
        if not force:
            raise OutDirError(
                f"{str(path)!r} is not empty ({shown}); the files of a results folder belong to one run: "
                "choose a new folder, or add --force to delete its contents first"
            )
        if marker is None:
            raise OutDirError(
                f"{str(path)!r} is not empty ({shown}) and is not a pf-gym results folder (no {MARKER}); "
                "--force only replaces a pf-gym run's folder: choose a new or empty folder"
            )
        try:
            for p in path.iterdir():
                shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
        except OSError as e:
            raise OutDirError(f"cannot delete the contents of {str(path)!r}: {_why(e)}") from None
    doc = {
        "pf_gym": "results folder of one run",
        "argv": list(sys.argv if argv is None else argv),
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started_utc": _now(),
        "state": "running",
        "created_folder": made or created,
    }
    try:
        _write_marker(path, doc, exclusive=True)
    except FileExistsError:
        raise OutDirError(f"{str(path)!r} was just taken by another run; choose another folder") from None
    except OSError as e:
        raise OutDirError(f"cannot write in the folder {str(path)!r}: {_why(e)}") from None
    return path


def default_out_dir(root="runs", *, argv=None) -> Path:
    """A new folder ``runs/<UTC time to the millisecond>`` (``-2``, ``-3``, … if taken), claimed for this run."""
    now = _dt.datetime.now(_dt.timezone.utc)
    stamp = now.strftime("%Y%m%dT%H%M%S") + f".{now.microsecond // 1000:03d}Z"
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise OutDirError(f"{str(root)!r} is a file, not a folder")
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutDirError(f"cannot create the folder {str(root)!r}: {_why(e)}") from None
    for k in range(1, 10_000):
        path = root / (stamp if k == 1 else f"{stamp}-{k}")
        try:
            path.mkdir()
        except FileExistsError:
            continue
        except OSError as e:
            raise OutDirError(f"cannot create the folder {str(path)!r}: {_why(e)}") from None
        return claim_out_dir(path, argv=argv, created=True)
    raise OutDirError(f"no free folder name under {str(root)!r} for {stamp}")


def finish_out_dir(path, state: str, exit_status: int) -> None:
    """Record the end of the run in the folder's :data:`MARKER`; a folder it created and left empty is removed.

    ``state``: ``"finished"`` (every file written), ``"interrupted"``, ``"failed"``.
    """
    path = Path(path)
    marker = read_marker(path)
    if marker is None or marker.get("pid") != os.getpid():
        return
    try:
        others = [p for p in path.iterdir() if p.name != MARKER]
        if not others:
            (path / MARKER).unlink()
            if marker.get("created_folder"):
                path.rmdir()
            return
        marker.update(state=state, exit_status=int(exit_status), finished_utc=_now())
        _write_marker(path, marker, exclusive=False)
    except OSError:
        pass
