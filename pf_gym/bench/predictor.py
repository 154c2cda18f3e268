"""Asking a controller for the actions of a batch of episodes: batched when it can, row by row otherwise."""

from __future__ import annotations

import numpy as np

from pf_gym.model.dynamics import NU


class Predictor:
    """Calls ``predict`` on the whole batch if the controller accepts one, else row by row.

    Returns actions ``(m, 7)`` and ``{row: message}`` for rows whose action could
    not be computed (exception or non-finite values).
    """

    def __init__(self, controller, n: int):
        self.c = controller
        self.batched = None  # unknown until the first call
        self.state = None
        self.states = [None] * n
        self.first = True
        self._es_cache = None

    def _row(self, obs_i, i, start):
        a, self.states[i] = self.c.predict(obs_i, state=self.states[i], episode_start=np.array([start]), deterministic=True)
        a = np.asarray(a, dtype=np.float64).reshape(-1)
        if a.shape != (NU,):
            raise ValueError(f"predict returned an action of shape {a.shape}, expected ({NU},)")
        return a

    def __call__(self, obs, active):
        m = obs.shape[0]
        start = self.first
        self.first = False
        errors = {}
        if self.batched is not False:
            try:
                es = self._es_first if start else self._es
                a, st = self.c.predict(obs, state=self.state, episode_start=es(m), deterministic=True)
                a = np.asarray(a, dtype=np.float64)
                if a.shape == (m, NU):
                    self.batched, self.state = True, st
                    if np.isfinite(a).all():
                        return a, errors
                    bad = ~np.all(np.isfinite(a), axis=1) & active
                    for i in np.flatnonzero(bad):
                        errors[int(i)] = f"non-finite action {a[i].tolist()}"
                    return np.where(np.isfinite(a), a, 0.0), errors
                if self.batched:
                    raise ValueError(f"predict returned actions of shape {a.shape}, expected {(m, NU)}")
            except Exception:
                if self.batched:  # worked before: isolate the failing rows below, stay batched afterwards
                    return self._rows(obs, active, start, errors, keep_batched=True)
            self.batched = False
        return self._rows(obs, active, start, errors)

    @staticmethod
    def _es_first(m):
        return np.ones(m, dtype=bool)

    def _es(self, m):
        if self._es_cache is None or self._es_cache.shape[0] != m:
            self._es_cache = np.zeros(m, dtype=bool)
        return self._es_cache

    def _rows(self, obs, active, start, errors, keep_batched=False):
        out = np.zeros((obs.shape[0], NU))
        for i in np.flatnonzero(active):
            try:
                a = self._row(obs[i], i, start)
            except Exception as e:  # one episode's failure must not end the others
                errors[int(i)] = f"{type(e).__name__}: {e}"
                continue
            if not np.all(np.isfinite(a)):
                errors[int(i)] = f"non-finite action {a.tolist()}"
                continue
            out[i] = a
        if keep_batched:
            self.batched = True
        return out, errors

    def keep(self, mask) -> bool:
        """Drop finished rows; ``False`` if the controller's batch state cannot be sliced."""
        if self.batched and self.state is not None:
            return False
        self.states = [s for s, k in zip(self.states, mask) if k]
        return True
