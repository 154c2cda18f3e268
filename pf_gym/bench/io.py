"""Result files: atomic writes, CSV / JSON / Markdown / trajectories, and the run's provenance."""

from __future__ import annotations

import csv
import datetime as _dt
import io
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

#: row fields kept out of results.csv (they stay in results.json)
CSV_EXCLUDE = ("traceback",)


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to a temporary file next to ``path``, then rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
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
    """Versions, commit, platform, time and command line, stored with every result."""
    import numba

    from pf_gym import __version__

    return {
        "pf_gym_version": __version__,
        "git_commit": git_commit(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "numba": numba.__version__,
        "platform": platform.platform(),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "argv": list(sys.argv if argv is None else argv),
    }


def default_out_dir() -> Path:
    """``runs/<UTC timestamp>`` in the current directory."""
    return Path("runs") / _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
