"""The array layouts of the compiled step: observation, ``aux`` (the numeric ``info``), failures, config, bodies.

:mod:`pf_gym.envs.kernel` re-exports every name here; import them from either.

* ``OBS_*`` -- the observation row (state, pose error, twist error);
* ``A_*`` / :data:`AUX_FIELDS` -- one ``aux`` row per body: the ``info`` scalars,
  the applied disturbance, the clip flag, the failure code, and (appended) the
  contour error and its closest-point parameter, and the applied input;
* ``FAIL_*`` / :data:`FAILURES` -- failure codes and their names (``info["failure"]``);
* :data:`STEP_CONFIG` -- the kernel's configuration record (:func:`step_config`);
* :data:`BODY_FIELDS` / :class:`Bodies` -- the per-body arrays as one numba structure, and
  :class:`BodyArrays`, the same arrays as a named tuple for the kernels' inner loops.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit
from numba.core import types
from numba.experimental import structref

from pf_gym.model.dynamics import NU, NX

# --- observation layout ---------------------------------------------------------------------
OBS_QE = NX  #: q̂_e = q̂ ∘ q̂_d*(θ) (eq. 6): rotation part (4) then dual part (4)
OBS_QE_D = OBS_QE + 4  #: its dual part
OBS_WE = NX + 8  #: ω̂_e (eq. 15b) as a dual vector [0, a | 0, b]: entries OBS_WE and OBS_WE + 4 are 0
OBS_WE_A = OBS_WE + 1  #: first entry of its angular part a (world frame)
OBS_WE_B = OBS_WE + 5  #: first entry of its linear part b
OBS_DIM = NX + 16
OBS_STATE = slice(0, NX)  #: the (observed) state, layout of :mod:`pf_gym.model.dynamics`
OBS_QE_SLICE = slice(OBS_QE, OBS_QE + 8)
OBS_WE_SLICE = slice(OBS_WE, OBS_WE + 8)

# --- aux layout: the numeric part of ``info``, one row per body --------------------------------
AUX_FIELDS = (
    "t",
    "theta",
    "theta_dot",
    "position_error",
    "attitude_error",
    "attitude_distance",
    "transverse_distance",
    "int_position_error",
    "int_attitude_error",
    "dist_fx",
    "dist_fy",
    "dist_fz",
    "dist_tx",
    "dist_ty",
    "dist_tz",
    "action_clipped",
    "failure",
    "terminated",
    "contour_error",
    "closest_theta",
    "applied_fx",
    "applied_fy",
    "applied_fz",
    "applied_tx",
    "applied_ty",
    "applied_tz",
    "applied_theta_ddot",
)
A_T, A_THETA, A_THETA_DOT, A_PE, A_AE, A_AD, A_DPERP, A_IPE, A_IAE = range(9)
A_DIST = 9  #: applied disturbance wrench [f_world(3), τ_body(3)], 6 entries
A_CLIP, A_FAIL, A_TERM = 15, 16, 17
#: contour error (distance to the path, m) and the parameter θ* of the closest path point; only
#: computed with a ``tube_radius`` or an ``arrival_radius`` (0 otherwise); θ* is unwrapped on a closed path (counts laps)
A_CONTOUR, A_THETA_STAR = 18, 19
A_U = 20  #: the input u_Γ the plant applied over the last period (after delay and clipping), 7 entries
NAUX = len(AUX_FIELDS)
AUX_DIST = slice(A_DIST, A_DIST + 6)
AUX_U = slice(A_U, A_U + NU)
assert AUX_FIELDS[A_DPERP] == "transverse_distance" and AUX_FIELDS[A_CLIP] == "action_clipped"
assert AUX_FIELDS[A_CONTOUR] == "contour_error" and AUX_FIELDS[A_U] == "applied_fx" and NAUX == A_U + NU

#: ``aux[A_FAIL]`` codes and their names (``info["failure"]``)
FAIL_NONE, FAIL_NONFINITE, FAIL_POSITION, FAIL_SPEED, FAIL_ANGULAR_SPEED, FAIL_TUBE, FAIL_OFF_PATH = range(7)
FAILURES = (
    "",
    "non-finite state",
    "position error bound exceeded",
    "speed bound exceeded",
    "angular speed bound exceeded",
    "left the tube",
    "finished off the path",
)

#: ``timing`` columns: ``T > 0`` selects the clock-driven timing law ``θ = θ_start + t/T``
TIMING_T, TIMING_THETA_START = 0, 1

#: the wrench entries of an action that ``action_delay`` delays (θ̈, the virtual input, acts at once)
NDELAY = 6

# --- step configuration ------------------------------------------------------------------------
STEP_CONFIG = np.dtype(
    [
        ("dt", "f8"),
        ("substeps", "i8"),
        ("theta_tolerance", "f8"),
        ("max_position_error", "f8"),
        ("max_speed", "f8"),
        ("max_angular_speed", "f8"),
        ("w_progress", "f8"),
        ("w_position", "f8"),
        ("w_attitude", "f8"),
        ("w_effort", "f8"),
        ("progress_scale", "f8"),
        ("position_scale", "f8"),
        ("effort_scale", "f8"),
        ("action_low", "f8", (NU,)),
        ("action_high", "f8", (NU,)),
        ("obs_low", "f8", (OBS_DIM,)),
        ("obs_high", "f8", (OBS_DIM,)),
        ("theta0", "f8"),
        ("h", "f8"),
        ("thetaf", "f8"),
        ("t_truncate", "f8"),
        # plant options (defaults: off) -- see TaskConfig
        ("has_gravity", "b1"),
        ("gravity", "f8", (3,)),
        ("force_norm_limit", "f8"),  # inf: none
        ("torque_norm_limit", "f8"),  # inf: none
        ("arrival_radius", "f8"),  # inf: none
        ("follow_closest", "b1"),  # follow the closest point θ* (a tube or an arrival radius)
        ("closed", "b1"),  # a closed path: θ* is unwrapped across the seam θf ≡ θ0
        ("contact_radius", "f8"),  # θ* is followed once the body is this close to the path near θ (inf: from reset)
        ("tube_radius", "f8"),  # inf: none
        ("tube_half_window", "f8"),  # θ window of the warm-started closest-point search
        ("tube_coarse", "i8"),  # its coarse samples
    ]
)


def step_config(**values) -> np.ndarray:
    """A one-element record array of :data:`STEP_CONFIG`; every field must be given."""
    missing = sorted(set(STEP_CONFIG.names) - set(values))
    unknown = sorted(set(values) - set(STEP_CONFIG.names))
    if missing or unknown:
        raise ValueError(f"step_config: missing fields {missing}, unknown fields {unknown}")
    cfg = np.zeros(1, dtype=STEP_CONFIG)
    for k, v in values.items():
        cfg[0][k] = v
    return cfg


# --- per-body arrays as one named structure ----------------------------------------------------
BODY_FIELDS = (
    "x",
    "t",
    "mass",
    "J",
    "Jinv",
    "timing",
    "pulses",
    "wind",
    "noise",
    "obs_noise",
    "delay",
    "delay_head",
    "obs",
    "aux",
    "reward",
    "terminated",
    "truncated",
)


@structref.register
class _BodiesType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class Bodies(structref.StructRefProxy):
    """The per-body arrays the kernel reads and writes (one row per body; see :data:`BODY_FIELDS`).

    ``x`` (N, 15) state, ``t`` (N,) clock, ``mass`` (N,), ``J`` and ``Jinv``
    (N, 3, 3) of the episode, ``timing`` (N, 2), ``pulses`` (N, K, PULSE_WIDTH),
    ``wind`` (N, M, WIND_WIDTH), ``noise`` (N, 6) and ``obs_noise`` (N, 12) draws
    of this period, ``delay`` (N, k, 6) the wrenches waiting to be applied
    (``action_delay = k``) and ``delay_head`` (N,) int64 the slot of the oldest,
    outputs ``obs`` (N, OBS_DIM), ``aux`` (N, NAUX), ``reward`` (N,),
    ``terminated`` and ``truncated`` (N,) bool. Fields are the arrays themselves
    (no copies): writing through the kernel writes the caller's arrays.
    """

    def __new__(cls, *arrays):
        if len(arrays) != len(BODY_FIELDS):
            raise TypeError(f"Bodies takes the arrays {BODY_FIELDS}, got {len(arrays)}")
        return _new_bodies(*arrays)


structref.define_proxy(Bodies, _BodiesType, list(BODY_FIELDS))


@njit(cache=True)
def _new_bodies(
    x, t, mass, J, Jinv, timing, pulses, wind, noise, obs_noise, delay, delay_head, obs, aux, reward, terminated, truncated
):
    """:class:`Bodies` built in a cached compiled function: numba compiles the constructor that
    ``StructRefProxy.__new__`` calls from Python afresh in every process (about 0.5 s, uncacheable);
    built here, it is loaded from the kernel cache like the kernels."""
    return Bodies(
        x, t, mass, J, Jinv, timing, pulses, wind, noise, obs_noise, delay, delay_head, obs, aux, reward, terminated, truncated
    )


#: the fields of :class:`Bodies` as a named tuple: what the inner loops of the kernels take. They are
#: compiled without numba's reference counting (``_nrt=False``: no atomic count per array view and
#: call, about half the cost of a body-step), so they allocate nothing; :func:`body_arrays` makes one
#: inside a compiled function from a :class:`Bodies`, whose type is cheap to dispatch on from Python.
BodyArrays = namedtuple("BodyArrays", BODY_FIELDS)
