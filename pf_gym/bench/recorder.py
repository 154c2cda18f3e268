"""Trajectories of a batch of episodes: every ``record_every``-th period of every body, written by one compiled call.

Rows are appended to one growing buffer (column 0 the episode's id, then the
layout :data:`TRAJ_COLUMNS`) and split per episode at the end
(:meth:`Recorder.trajectories`). The action recorded is the input the plant
applied over the period ending at ``t`` (the kernel's ``AUX_U``: the action
chosen ``action_delay`` periods earlier, clipped to the box and the norm
limits; θ̈ is 0 under a timing law); zero at reset.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from pf_gym.algebra.compiled import NJIT
from pf_gym.envs import kernel as K
from pf_gym.model.dynamics import NU, NX, THETA, THETA_DOT

#: trajectory columns (name, width); the action and disturbance are those applied over the period ending at ``t``
TRAJ_COLUMNS = (
    ("t", 1),
    ("state", NX),
    ("action", NU),
    ("qe", 8),
    ("position_error", 1),
    ("attitude_error", 1),
    ("transverse_distance", 1),
    ("disturbance", 6),
    ("theta_vd", 1),
)
TRAJ_WIDTH = sum(w for _, w in TRAJ_COLUMNS)
#: which rows :func:`record_rows` writes: all, the active ones not done this period, the ones done this period
ALL, RUNNING, DONE = 0, 1, 2
_C_X, _C_U, _C_QE, _C_PE = 2, 2 + NX, 2 + NX + NU, 2 + NX + NU + 8
_C_DIST, _C_VD = _C_PE + 3, _C_PE + 9


@nb.njit(**NJIT)
def record_rows(buf, pos, ids, which, active, done, t, x, obs, aux, tde, has_tde):
    """Append the selected rows (``which``; ``done`` is nonzero for the rows done this period) at ``buf[pos:]``.

    Returns the new ``pos``, or −1 if ``buf`` is too small (nothing is written then).
    """
    n = x.shape[0]
    need = 0
    for i in range(n):
        if which == ALL or (which == RUNNING and active[i] and done[i] == 0.0) or (which == DONE and done[i] != 0.0):
            need += 1
    if pos + need > buf.shape[0]:
        return -1
    for i in range(n):
        if not (which == ALL or (which == RUNNING and active[i] and done[i] == 0.0) or (which == DONE and done[i] != 0.0)):
            continue
        r = buf[pos]
        r[0] = ids[i]
        r[1] = t[i]
        for k in range(NX):
            r[_C_X + k] = x[i, k]
        for k in range(NU):
            r[_C_U + k] = aux[i, K.A_U + k]
        for k in range(8):
            r[_C_QE + k] = obs[i, K.OBS_QE + k]
        r[_C_PE] = aux[i, K.A_PE]
        r[_C_PE + 1] = aux[i, K.A_AE]
        r[_C_PE + 2] = aux[i, K.A_DPERP]
        for k in range(6):
            r[_C_DIST + k] = aux[i, K.A_DIST + k]
        r[_C_VD] = x[i, THETA_DOT] - tde[i] if has_tde else np.nan
        pos += 1
    return pos


class Recorder:
    """The recorded rows of a batch of ``n`` episodes (module docstring)."""

    def __init__(self, n: int, rows_per_episode: int = 64):
        self.n = n
        self.buf = np.empty((max(64, n * rows_per_episode), 1 + TRAJ_WIDTH))  # doubled when full
        self.pos = 0

    def record(self, which, ids, active, done, b, tde) -> None:
        """Append the rows of batch ``b`` selected by ``which`` (ids ``ids``, ``done`` nonzero for the rows done this
        period, θ̇ − θ_vd ``tde`` or ``None``)."""
        args = (ids, which, active, done, b.t, b.x, b.obs, b.aux, b.x[:, 0] if tde is None else tde, tde is not None)
        pos = record_rows(self.buf, self.pos, *args)
        while pos < 0:
            self.buf = np.concatenate([self.buf, np.empty_like(self.buf)])
            pos = record_rows(self.buf, self.pos, *args)
        self.pos = pos

    def trajectories(self) -> list:
        """Per episode, a :func:`trajectory_dict` of its rows in time order (``None`` if none were recorded)."""
        if self.pos == 0:
            return [None] * self.n
        data = self.buf[: self.pos]
        order = np.argsort(data[:, 0], kind="stable")
        data = data[order]
        bounds = np.searchsorted(data[:, 0], np.arange(self.n + 1))
        out = []
        for i in range(self.n):
            block = data[bounds[i] : bounds[i + 1], 1:]
            # a row recorded twice at its last step (periodic + final) appears twice: drop exact repeats in t
            if block.shape[0] > 1:
                block = block[np.concatenate([[True], np.diff(block[:, 0]) > 0])]
            out.append(trajectory_dict(block) if block.shape[0] else None)
        return out


def trajectory_dict(block: np.ndarray) -> dict:
    """Named columns of a recorded block (see :data:`TRAJ_COLUMNS`); adds ``theta`` and ``theta_dot``."""
    d, c = {}, 0
    for name, w in TRAJ_COLUMNS:
        d[name] = block[:, c] if w == 1 else block[:, c : c + w]
        c += w
    d["theta"] = d["state"][:, THETA]
    d["theta_dot"] = d["state"][:, THETA_DOT]
    return d
