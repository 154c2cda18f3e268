"""The ``info`` dict of ``PoseFollowing-v0`` from the kernel's ``aux`` rows: one owner for both envs.

Keys (the same at reset and at every step): :data:`INFO_SCALARS` as floats,
then ``disturbance`` (the wrench ``[f_world, τ_body]`` applied during the last
period), ``action_clipped`` (bool) and ``failure`` (a name of
:data:`pf_gym.envs.kernel.FAILURES`, ``""`` if none).
"""

from __future__ import annotations

import numpy as np

from pf_gym.envs import kernel as K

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


def infos_from_aux(aux: np.ndarray, rows: np.ndarray | None = None) -> dict:
    """Batched ``info`` (Gymnasium's vector convention: arrays over bodies plus ``_key`` masks).

    With ``rows`` (bool mask) only those bodies carry values; the others hold
    zeros (``None`` for object arrays) and their mask entry is ``False``.
    """
    n = aux.shape[0]
    info = {}

    def put(key, value):
        if rows is not None:
            value[~rows] = None if value.dtype == object else 0
        info[key] = value
        info["_" + key] = np.ones(n, dtype=bool) if rows is None else rows.copy()

    for col, key in enumerate(INFO_SCALARS):
        put(key, aux[:, col].copy())
    put("disturbance", aux[:, K.AUX_DIST].copy())
    put("action_clipped", aux[:, K.A_CLIP] > 0.0)
    put("failure", _FAILURE_NAMES[aux[:, K.A_FAIL].astype(np.intp)])
    return info
