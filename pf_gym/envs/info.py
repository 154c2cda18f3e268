"""The ``info`` dict of ``PoseFollowing-v0`` from the kernel's ``aux`` rows: one owner for both envs.

Keys (the same at reset and at every step): :data:`INFO_SCALARS` as floats,
then ``disturbance`` (the wrench ``[f_world, τ_body]`` applied during the last
period), ``action_clipped`` (bool) and ``failure`` (a name of
:data:`pf_gym.envs.kernel.FAILURES`, ``""`` if none). Plant options add the
keys of :class:`InfoExtras` (only when set, so the default info costs nothing more).
"""

from __future__ import annotations

import numpy as np

from pf_gym.envs import kernel as K
from pf_gym.model import disturbances as dist

#: the float entries of ``info``, in the order of the kernel's aux layout
INFO_SCALARS = K.AUX_FIELDS[: K.A_DIST]
INFO_KEYS = (*INFO_SCALARS, "disturbance", "action_clipped", "failure")
_FAILURE_NAMES = np.array(K.FAILURES, dtype=object)


def info_from_aux(aux: np.ndarray) -> dict:
    """The ``info`` dict of one body from its ``aux`` row (a dict literal: this runs at every step)."""
    v = aux.tolist()
    return {
        "t": v[K.A_T],
        "theta": v[K.A_THETA],
        "theta_dot": v[K.A_THETA_DOT],
        "position_error": v[K.A_PE],
        "attitude_error": v[K.A_AE],
        "attitude_distance": v[K.A_AD],
        "transverse_distance": v[K.A_DPERP],
        "int_position_error": v[K.A_IPE],
        "int_attitude_error": v[K.A_IAE],
        "disturbance": aux[K.AUX_DIST].copy(),
        "action_clipped": v[K.A_CLIP] > 0.0,
        "failure": K.FAILURES[int(v[K.A_FAIL])],
    }


assert tuple(info_from_aux(np.zeros(K.NAUX))) == INFO_KEYS


class InfoExtras:
    """The ``info`` keys that plant options add, for one :class:`~pf_gym.envs.config.TaskConfig`.

    * ``contour_error`` (float, m) with a ``tube_radius``;
    * ``applied_action`` (7,) with an ``action_delay`` or a norm limit: the input
      the plant applied over the last period (after delay and clipping);
    * ``episode_mass`` (float) and ``episode_inertia`` (3×3) with
      ``mass_randomization`` or ``model_mismatch``: the simulated body's true
      values, for analysis only.
    """

    def __init__(self, cfg):
        self.contour = cfg.tube_radius is not None
        self.applied = cfg.action_delay > 0 or cfg.force_norm_limit is not None or cfg.torque_norm_limit is not None
        self.model = dist.randomizes_model(cfg.disturbances)
        self.any = self.contour or self.applied or self.model

    @property
    def keys(self) -> tuple:
        return (
            ("contour_error",) * self.contour
            + ("applied_action",) * self.applied
            + ("episode_mass", "episode_inertia") * self.model
        )

    def add(self, info: dict, batch, i: int) -> dict:
        """Add the keys of body ``i`` of ``batch`` (a :class:`~pf_gym.envs.simulator.Batch`) to ``info``."""
        aux = batch.aux[i]
        if self.contour:
            info["contour_error"] = float(aux[K.A_CONTOUR])
        if self.applied:
            info["applied_action"] = aux[K.AUX_U].copy()
        if self.model:
            info["episode_mass"] = float(batch.mass[i])
            info["episode_inertia"] = batch.J[i].copy()
        return info

    def add_batched(self, info: dict, batch, rows: np.ndarray | None = None) -> dict:
        """Add the keys as arrays over the bodies of ``batch`` (with ``_key`` masks, as :func:`infos_from_aux`)."""
        n = batch.aux.shape[0]
        values = {}
        if self.contour:
            values["contour_error"] = batch.aux[:, K.A_CONTOUR].copy()
        if self.applied:
            values["applied_action"] = batch.aux[:, K.AUX_U].copy()
        if self.model:
            values["episode_mass"] = batch.mass.copy()
            values["episode_inertia"] = batch.J.copy()
        for key, value in values.items():
            if rows is not None:
                value[~rows] = 0
            info[key] = value
            info["_" + key] = np.ones(n, dtype=bool) if rows is None else rows.copy()
        return info


def infos_from_aux(aux: np.ndarray, rows: np.ndarray | None = None) -> dict:
    """Batched ``info`` (Gymnasium's vector convention: arrays over bodies plus ``_key`` masks).

    With ``rows`` (bool mask) only those bodies carry values; the others hold
    zeros (``None`` for object arrays) and their mask entry is ``False``. The
    float columns are copied in one pass (rows of one transposed copy) and the
    masks are rows of one array, so the cost does not grow with the key count.
    """
    n = aux.shape[0]
    info = {}
    # one transposed copy for every float key and the disturbance (its (n, 6) is a view of rows of it)
    cols = np.ascontiguousarray(aux[:, : K.A_CLIP].T)
    if rows is None:
        masks = np.ones((len(INFO_KEYS), n), dtype=bool)
    else:
        cols[:, ~rows] = 0.0
        masks = np.repeat(rows[None], len(INFO_KEYS), axis=0)
    for col, key in enumerate(INFO_SCALARS):
        info[key] = cols[col]
        info["_" + key] = masks[col]
    j = len(INFO_SCALARS)
    clip = aux[:, K.A_CLIP] > 0.0
    codes = aux[:, K.A_FAIL]
    failure = _FAILURE_NAMES[codes.astype(np.intp)] if codes.any() else _no_failures(n)
    if rows is not None:
        clip[~rows] = False
        if failure.flags.writeable:
            failure[~rows] = None
        else:
            failure = np.where(rows, failure, None)
    dist_ = cols[K.A_DIST : K.A_CLIP].T
    for k, (key, value) in enumerate((("disturbance", dist_), ("action_clipped", clip), ("failure", failure))):
        info[key] = value
        info["_" + key] = masks[j + k]
    return info


_NO_FAILURES: dict = {}


def _no_failures(n: int) -> np.ndarray:
    """A read-only ``(n,)`` object array of ``""`` (no body failed), shared between steps."""
    a = _NO_FAILURES.get(n)
    if a is None:
        if len(_NO_FAILURES) > 8:
            _NO_FAILURES.clear()
        a = _NO_FAILURES[n] = np.full(n, "", dtype=object)
        a.flags.writeable = False
    return a
