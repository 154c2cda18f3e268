"""Asking a controller for the actions of a batch of episodes: batched when it can, one observation at a time otherwise.

A controller that declares ``batched = True`` (or ``False``) is called that way;
otherwise the first call tries the whole batch ``(N, obs_dim)`` and falls back
to one observation per call if that raises or returns anything but ``(N, 7)``.
A per-observation controller gets **its own instance per episode** -- a fresh
one from its factory when the harness has one (a spec, a class), else a deep
copy of the object as it was before the first call (sharing the env and its
plant) -- so a controller that keeps its memory in attributes sees one episode
only. Each call gets a fresh copy of the observation (the harness's buffers
are rewritten in place every period); the project's own controllers, which keep
no reference to it, read the buffer directly.
"""

from __future__ import annotations

import copy

import numba as nb
import numpy as np

from pf_gym.algebra.compiled import NJIT
from pf_gym.model.dynamics import NU

_SHAPE = (NU,)
ES_TRUE = np.ones(1, dtype=bool)
ES_FALSE = np.zeros(1, dtype=bool)
ES_TRUE.flags.writeable = False
ES_FALSE.flags.writeable = False


@nb.njit(**NJIT)
def non_finite_rows(u, active, bad) -> int:
    """Mark in ``bad`` the active rows of ``u`` with a non-finite entry; returns how many."""
    n = 0
    for i in range(u.shape[0]):
        b = False
        if active[i]:
            for k in range(u.shape[1]):
                if not np.isfinite(u[i, k]):
                    b = True
        bad[i] = b
        n += b
    return n


def _message(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"


class Predictor:
    """The actions ``(m, 7)`` of a batch of ``n`` episodes from ``controller`` (module docstring).

    ``factory()`` makes a fresh controller (for per-observation controllers);
    without it, deep copies are used, sharing the objects in ``share`` (the env,
    its plant). ``copy_obs=False`` passes the batch's observation buffer itself
    to a batched controller.
    """

    def __init__(self, controller, n: int, *, factory=None, share=(), copy_obs: bool = True):
        self.c = controller
        declared = getattr(controller, "batched", None)
        self.batched = declared if isinstance(declared, bool) else None
        self.factory = factory
        self.copy_obs = copy_obs
        self.memo = {id(x): x for x in share}
        self.template = None
        if self.batched is not True and factory is None:
            try:
                self.template = copy.deepcopy(controller, dict(self.memo))
            except Exception as e:  # reported only if a per-observation instance is needed
                self.template = e
        self.state = None
        self.rows = None
        self.states = [None] * n
        self.first = True
        self.out = np.zeros((n, NU))
        self._es = np.zeros(n, dtype=bool)

    def __call__(self, obs, active, idx):
        """Actions for the rows ``idx`` (list of ints; ``active`` the same as a mask) and ``{row: message}`` of failed rows."""
        start = self.first
        self.first = False
        if self.rows is not None:  # one instance per episode, made: the per-observation path
            return self._one_by_one(obs, idx, start, self.rows)
        m = obs.shape[0]
        if self.batched is not False:
            try:
                a, st = self.c.predict(
                    obs.copy() if self.copy_obs else obs,
                    state=self.state,
                    episode_start=np.ones(m, dtype=bool) if start else self._episode_start(m),
                    deterministic=True,
                )
                a = np.asarray(a, dtype=np.float64)
                if a.shape == (m, NU):
                    self.batched, self.state = True, st
                    return (a if a.flags.writeable and a.flags.c_contiguous else np.array(a)), {}
                if self.batched:
                    raise ValueError(f"predict returned actions of shape {a.shape}, expected {(m, NU)}")
            except Exception:
                if self.batched:  # worked before: find the failing rows one by one, stay batched afterwards
                    return self._one_by_one(obs, idx, start, [self.c] * m)
            self.batched = False
        if self.rows is None:
            try:
                self.rows = self._instances(m)
            except Exception as e:
                msg = f"cannot give each episode its own instance of this per-observation controller ({_message(e)}); pass its class or factory, or accept a batch in predict"
                return self.out, {i: msg for i in idx}
        return self._one_by_one(obs, idx, start, self.rows)

    def _episode_start(self, m):
        if self._es.shape[0] != m:
            self._es = np.zeros(m, dtype=bool)
        return self._es

    def _instances(self, m) -> list:
        if self.factory is not None:
            rows = [self.factory() for _ in range(m)]
        elif isinstance(self.template, Exception):
            raise self.template
        else:
            rows = [copy.deepcopy(self.template, dict(self.memo)) for _ in range(m)]
        for c in rows:
            reset = getattr(c, "reset", None)
            if callable(reset):
                reset()
        return rows

    def _one_by_one(self, obs, idx, start, ctrls):
        out = self.out  # as many rows as the batch (compacted with it)
        obs = obs.copy()
        es = ES_TRUE if start else ES_FALSE
        states = self.states
        errors = {}
        for i in idx:
            try:
                a, states[i] = ctrls[i].predict(obs[i], state=states[i], episode_start=es, deterministic=True)
                if type(a) is not np.ndarray or a.shape != _SHAPE:
                    a = np.asarray(a, dtype=np.float64)
                    if a.shape != _SHAPE:
                        raise ValueError(f"predict returned an action of shape {a.shape}, expected ({NU},)")
                out[i] = a
            except Exception as e:  # one episode's failure must not end the others
                errors[i] = _message(e)
                out[i] = 0.0
        return out, errors

    def keep(self, mask) -> bool:
        """Drop finished rows; ``False`` if the controller's batch state cannot be sliced."""
        if self.batched and self.state is not None:
            return False
        self.states = [s for s, k in zip(self.states, mask) if k]
        if self.rows is not None:
            self.rows = [c for c, k in zip(self.rows, mask) if k]
        self.out = np.ascontiguousarray(self.out[np.asarray(mask, dtype=bool)])
        return True
