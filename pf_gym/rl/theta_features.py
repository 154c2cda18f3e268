"""The θ-policy's observation, shared by ``ThetaPolicy-v0`` and the harness controller.

* :class:`ThetaFeatures` -- the policy's observation, computed from
  ``PoseFollowing-v0`` observations and the applied actions only
  (its action mapping and inner loop: :mod:`pf_gym.rl.theta_loop`);
* :func:`default_disturbances`, :func:`default_random_start` -- ``ThetaPolicy-v0``'s training defaults.

Used by :class:`pf_gym.rl.theta_policy.ThetaPolicyEnv` and
:class:`pf_gym.rl.LearnedThetaController`, so that a policy behaves identically
in both.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from pf_gym.algebra.compiled import NJIT, dq_translation, matvec, qrot_inv, vcross, vdot, vnorm, vscale, vsub
from pf_gym.envs.kernel import OBS_DIM, OBS_QE, OBS_QE_D, OBS_WE_A, OBS_WE_B
from pf_gym.model import disturbances as dist
from pf_gym.model.dynamics import THETA, THETA_DOT, X_P, X_V, X_W
from pf_gym.model.errors import lambda_log, transverse_sq
from pf_gym.model.plant import Plant
from pf_gym.model.references import table as T
from pf_gym.model.references.table import NCH, eval_into
from pf_gym.rl.theta_preview import PREVIEW_DIM, Preview

#: θ fractions (of the domain) ahead of θ at which the path curvature is observed
LOOKAHEAD = (0.0, 0.02, 0.05, 0.1)
#: every feature is clipped to ±FEATURE_CLIP after scaling
FEATURE_CLIP = 10.0
FEATURE_NAMES = (
    ("progress",)
    + ("theta_dot",)
    + tuple(f"rot_error_{a}" for a in "123")
    + tuple(f"pos_error_{a}" for a in "123")
    + tuple(f"ang_vel_error_{a}" for a in "123")
    + tuple(f"lin_vel_error_{a}" for a in "123")
    + ("d_perp", "d_perp_rate")
    + tuple(f"dist_force_{a}" for a in "123")
    + ("dist_torque",)
    + ("path_speed",)
    + tuple(f"curvature_{c}_{k}" for k in range(len(LOOKAHEAD)) for c in ("e2", "e3"))
)
FEATURE_DIM = len(FEATURE_NAMES)
#: first index of each feature group (the layout of FEATURE_NAMES)
F_PROGRESS, F_THETA_DOT, F_ROT, F_POS, F_ANG_VEL, F_LIN_VEL = 0, 1, 2, 5, 8, 11
F_DPERP, F_DPERP_RATE, F_FORCE, F_TORQUE, F_SPEED, F_CURVATURE = 14, 15, 16, 19, 20, 21
assert (
    FEATURE_NAMES[F_DPERP] == "d_perp"
    and FEATURE_NAMES[F_SPEED] == "path_speed"
    and FEATURE_NAMES[F_CURVATURE] == "curvature_e2_0"
)
# scales (divisors) of the features, in their units (rad, m, rad/s, m/s, m, m/s, N, N·m, m/s, 1/m)
S_ANGLE, S_POSITION, S_ANG_VEL, S_LIN_VEL, S_D_PERP, S_D_PERP_RATE = 0.5, 0.5, 1.0, 1.0, 0.2, 0.5
S_FORCE, S_TORQUE, S_SPEED, S_CURVATURE = 4.0, 0.01, 0.5, 0.5


def default_disturbances() -> tuple:
    """The randomized training disturbances (drawn anew at every reset).

    * a planar force/torque pulse in a random θ window (start ∈ [0.1, 0.9],
      length ∈ [0.02, 0.1]), force ≤ 6 N in a random world-xy direction, torque
      ≤ 0.02 N·m about ±z -- study 1's disturbance (4 N, 0.01 N·m, θ ∈ (0.38, 0.43))
      lies inside this family;
    * a second one in a random *time* window (start ∈ [0, 12] s, 0.2–1.5 s);
    * a steady wind: a random planar force ≤ 0.5 N for the whole episode
      (a time window covering it);
    * mass and inertia scaled by U(0.8, 1.2) (the inner law keeps the nominal
      values, so this is model error).
    """
    return (
        dist.RandomPulse(
            start=(0.1, 0.9),
            duration=(0.02, 0.1),
            force_magnitude=(0.0, 6.0),
            torque_magnitude=(0.0, 0.02),
            window="theta",
            planar=True,
        ),
        dist.RandomPulse(
            start=(0.0, 12.0),
            duration=(0.2, 1.5),
            force_magnitude=(0.0, 6.0),
            torque_magnitude=(0.0, 0.02),
            window="time",
            planar=True,
        ),
        dist.RandomPulse(
            start=(0.0, 0.0),
            duration=(1e4, 1e4),
            force_magnitude=(0.0, 0.5),
            torque_magnitude=(0.0, 0.0),
            window="time",
            planar=True,
        ),
        dist.MassRandomization(mass_range=(0.8, 1.2), inertia_range=(0.8, 1.2)),
    )


def default_random_start(reference) -> dict:
    """Training starts: within 0.3 m and 0.5 rad of the path, anchored in the first 60 % of θ, at rest."""
    span = reference.thetaf - reference.theta0
    return {"radius": 0.3, "max_angle": 0.5, "theta": (reference.theta0, reference.theta0 + 0.6 * span)}


@nb.njit(**NJIT)
def record_rows(obs, act, rows, high, dt, mass, grav, J, Jinv, dv, dw, elapsed):
    """Accumulate ``Σ (f/m + g) Δt`` and ``Σ J⁻¹(τ − ω × Jω) Δt`` of the clipped actions of ``rows`` (see :class:`ThetaFeatures`)."""
    for i in rows:
        f = [0.0, 0.0, 0.0]
        tau = [0.0, 0.0, 0.0]
        for k in range(3):
            f[k] = min(high[k], max(-high[k], act[i, k]))
            tau[k] = min(high[3 + k], max(-high[3 + k], act[i, 3 + k]))
        w = (obs[i, X_W], obs[i, X_W + 1], obs[i, X_W + 2])
        g = vcross(w, matvec(J, w))
        wdot = matvec(Jinv, (tau[0] - g[0], tau[1] - g[1], tau[2] - g[2]))
        for k in range(3):
            dv[i, k] += f[k] * dt / mass + grav[k] * dt
            dw[i, k] += wdot[k] * dt
        elapsed[i] += dt


@nb.njit(**NJIT)
def features_rows(obs, rows, tab, th0, h, thetaf, lookahead, mass, J, v_max, v0, w0, dv, dw, elapsed, dperp0, out):
    """Features of ``obs[rows]`` into ``out[rows]``; restarts the accumulation of those rows."""
    r = np.empty(NCH)
    span = thetaf - th0
    for i in rows:
        o = obs[i]
        th = o[THETA]
        thd = o[THETA_DOT]
        eval_into(tab, th0, h, th, r)
        qd = (r[T.Q], r[T.Q + 1], r[T.Q + 2], r[T.Q + 3])
        er = (o[OBS_QE], o[OBS_QE + 1], o[OBS_QE + 2], o[OBS_QE + 3])
        ed = (o[OBS_QE_D], o[OBS_QE_D + 1], o[OBS_QE_D + 2], o[OBS_QE_D + 3])
        _, lr = lambda_log(er, True)
        rot = qrot_inv(qd, (2.0 * lr[0], 2.0 * lr[1], 2.0 * lr[2]))
        pos = qrot_inv(qd, dq_translation(er, ed))
        wa = qrot_inv(qd, (o[OBS_WE_A], o[OBS_WE_A + 1], o[OBS_WE_A + 2]))
        wb = qrot_inv(qd, (o[OBS_WE_B], o[OBS_WE_B + 1], o[OBS_WE_B + 2]))
        dperp = math.sqrt(transverse_sq((o[X_P], o[X_P + 1], o[X_P + 2]), r))
        sp = vnorm((r[T.DP], r[T.DP + 1], r[T.DP + 2]))
        el = elapsed[i]
        fh = (0.0, 0.0, 0.0)
        th_norm = 0.0
        rate = 0.0
        if el > 0.0:
            fw = (
                (o[X_V] - v0[i, 0] - dv[i, 0]) * mass / el,
                (o[X_V + 1] - v0[i, 1] - dv[i, 1]) * mass / el,
                (o[X_V + 2] - v0[i, 2] - dv[i, 2]) * mass / el,
            )
            fh = qrot_inv(qd, fw)
            tw = matvec(
                J,
                (
                    (o[X_W] - w0[i, 0] - dw[i, 0]) / el,
                    (o[X_W + 1] - w0[i, 1] - dw[i, 1]) / el,
                    (o[X_W + 2] - w0[i, 2] - dw[i, 2]) / el,
                ),
            )
            th_norm = vnorm(tw)
            rate = (dperp - dperp0[i]) / el
        f = out[i]
        f[F_PROGRESS] = 2.0 * (th - th0) / span - 1.0
        f[F_THETA_DOT] = thd / v_max
        for k in range(3):
            f[F_ROT + k] = rot[k] / S_ANGLE
            f[F_POS + k] = pos[k] / S_POSITION
            f[F_ANG_VEL + k] = wa[k] / S_ANG_VEL
            f[F_LIN_VEL + k] = wb[k] / S_LIN_VEL
            f[F_FORCE + k] = fh[k] / S_FORCE
        f[F_DPERP] = dperp / S_D_PERP
        f[F_DPERP_RATE] = rate / S_D_PERP_RATE
        f[F_TORQUE] = th_norm / S_TORQUE
        f[F_SPEED] = sp * thd / S_SPEED
        # curvature vector κ = (p″ − (p″·t) t)/‖p′‖² at θ + Δ, on the e2, e3 of the frame there
        for j in range(lookahead.shape[0]):
            eval_into(tab, th0, h, min(thetaf, th + lookahead[j] * span), r)
            d1 = (r[T.DP], r[T.DP + 1], r[T.DP + 2])
            d2 = (r[T.DDP], r[T.DDP + 1], r[T.DDP + 2])
            s2 = vdot(d1, d1)
            c = vdot(d1, d2) / s2
            kap = vscale(1.0 / s2, vsub(d2, vscale(c, d1)))
            kp = qrot_inv((r[T.Q], r[T.Q + 1], r[T.Q + 2], r[T.Q + 3]), kap)
            f[F_CURVATURE + 2 * j] = kp[1] / S_CURVATURE
            f[F_CURVATURE + 2 * j + 1] = kp[2] / S_CURVATURE
        for k in range(f.shape[0]):
            f[k] = min(FEATURE_CLIP, max(-FEATURE_CLIP, f[k]))
        for k in range(3):
            v0[i, k] = o[X_V + k]
            w0[i, k] = o[X_W + k]
            dv[i, k] = 0.0
            dw[i, k] = 0.0
        elapsed[i] = 0.0
        dperp0[i] = dperp


class ThetaFeatures:
    """The θ-policy's observation, from ``PoseFollowing-v0`` observations (``(N, 31)``).

    Call :meth:`reset` at an episode start, :meth:`record` at every control
    period with the observation and the action applied from it, and
    ``features(obs)`` at every decision: it returns ``(N, FEATURE_DIM)`` float32
    and starts a new accumulation period. Nothing is read from the simulator's
    ground truth: the disturbance is *estimated* as the residual between the
    measured change of ``ṗ`` (``ω``) over the last decision period and the change
    the applied, clipped control predicts with the nominal model::

        f̂_dist = m (Δṗ − Σ (f_k/m + g) Δt) / Σ Δt                (world, then path frame)
        τ̂_dist = J (Δω − Σ J⁻¹(τ_k − ω_k × J ω_k) Δt) / Σ Δt       (body, its norm)

    It is exact (for ``J ∝ I`` and the nominal mass) for the piecewise-constant
    disturbances of :mod:`pf_gym.model.disturbances`: ``ṗ`` integrates a held force
    exactly, so ``f̂_dist`` is the mean disturbance force over the period. The
    nominal gravity ``g`` of the plant (eq. 1a) is part of the prediction, so it
    is not mistaken for a disturbance (for the paper's ``g = 0`` nothing changes).

    With ``preview=True`` the :data:`~pf_gym.rl.theta_preview.PREVIEW_NAMES`
    (:mod:`pf_gym.rl.theta_preview`: the time-optimal speed ahead, the clip state)
    follow, ``FEATURE_DIM + PREVIEW_DIM`` features in all (:attr:`dim`).

    ========  ==============================================================  =========
    index     feature (vectors in the path frame ``(e1, e2, e3)`` at θ)       scale
    ========  ==============================================================  =========
    0         progress ``2 (θ − θ0)/(θf − θ0) − 1``                          –
    1         ``θ̇ / v_max``                                                  –
    2–4       rotation error ``φ n`` of ``ln(λ q̂_e)`` (eq. 10)               0.5 rad
    5–7       position error ``p_e`` (translation of ``q̂_e``)                 0.5 m
    8–10      angular part of ``ω̂_e``                                        1 rad/s
    11–13     linear part of ``ω̂_e``                                         1 m/s
    14        ``d⊥``                                                          0.2 m
    15        ``ḋ⊥`` over the last decision period                            0.5 m/s
    16–18     disturbance force estimate                                      4 N
    19        disturbance torque estimate, norm                               0.01 N·m
    20        path speed ``‖p_d′(θ)‖ θ̇``                                      0.5 m/s
    21–28     curvature ``κ`` along ``e2``, ``e3`` of the frame at
              ``θ + Δ``, ``Δ ∈`` :data:`LOOKAHEAD` × the domain                0.5 1/m
    ========  ==============================================================  =========

    Every feature is clipped to ``±FEATURE_CLIP``. Both steps are compiled
    (:func:`record_rows`, :func:`features_rows`) and loop over the rows, so one
    object serves a single env or a batch.

    ``plant`` is the env's nominal :class:`~pf_gym.model.plant.Plant` (m, J, dt,
    the reference table), ``high`` its 7-D action bounds (default the plant's),
    ``v_max`` the top θ̇ command.
    """

    def __init__(self, plant: Plant, high, v_max: float, preview: bool = False):
        tab = plant.table
        self._tab = (tab.data, tab.theta0, tab.h, tab.thetaf)
        self.mass = float(plant.mass)
        self.gravity = np.ascontiguousarray(plant.gravity, dtype=np.float64)
        self.J = np.ascontiguousarray(plant.inertia)
        self.Jinv = np.ascontiguousarray(plant.inertia_inv)
        self.dt = float(plant.dt)
        hi = np.asarray(plant.action_high if high is None else high, dtype=np.float64)
        self.high = np.ascontiguousarray(hi[:6])
        self.v_max = float(v_max)
        self._look = np.asarray(LOOKAHEAD, dtype=np.float64)
        self.preview = Preview(plant, hi, v_max) if preview else None
        self.dim = FEATURE_DIM + (PREVIEW_DIM if preview else 0)
        self._alloc(0)

    def _alloc(self, n: int) -> None:
        self.n = n
        self.v0 = np.zeros((n, 3))
        self.w0 = np.zeros((n, 3))
        self.dv = np.zeros((n, 3))
        self.dw = np.zeros((n, 3))
        self.elapsed = np.zeros(n)
        self._all = np.arange(n, dtype=np.int64)
        self.dperp0 = np.zeros(n)
        self._out = np.zeros((n, self.dim))

    def _run(self, obs, rows) -> None:
        data, th0, h, thf = self._tab
        features_rows(
            obs,
            rows,
            data,
            th0,
            h,
            thf,
            self._look,
            self.mass,
            self.J,
            self.v_max,
            self.v0,
            self.w0,
            self.dv,
            self.dw,
            self.elapsed,
            self.dperp0,
            self._out,
        )
        if self.preview is not None:
            self.preview.into(obs, rows, self._out, FEATURE_DIM, FEATURE_CLIP)

    @staticmethod
    def _check(obs) -> np.ndarray:
        obs = np.ascontiguousarray(obs, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[1] < OBS_DIM:
            raise ValueError(f"observations must have shape (N, {OBS_DIM}) (PoseFollowing-v0's), got {obs.shape}")
        return obs

    def reset(self, obs, rows=None) -> None:
        """Start episodes at ``obs`` (``(N, 31)``) for ``rows`` (default all; reallocates if N changed)."""
        obs = self._check(obs)
        if rows is None or obs.shape[0] != self.n:
            self._alloc(obs.shape[0])
            rows = np.arange(obs.shape[0])
        if self.preview is not None:
            self.preview.reset_rows(self.n, rows)
        self.elapsed[rows] = 0.0
        self._run(obs, np.asarray(rows, dtype=np.int64))

    def record(self, obs, action, rows=None) -> None:
        """Accumulate the velocity change that ``action`` (``(N, 7)``, physical, applied from ``obs``) predicts,
        for ``rows`` (default all: a batch passes the rows still running, so that a row whose episode ended
        within a decision keeps the features of its last period, as a single env does)."""
        rows = self._all if rows is None else np.asarray(rows, dtype=np.int64)
        record_rows(
            self._check(obs),
            np.ascontiguousarray(action, dtype=np.float64),
            rows,
            self.high,
            self.dt,
            self.mass,
            self.gravity,
            self.J,
            self.Jinv,
            self.dv,
            self.dw,
            self.elapsed,
        )
        if self.preview is not None:
            self.preview.record(action, rows)

    def __call__(self, obs, rows=None) -> np.ndarray:
        """Features ``(len(rows), dim)`` of ``obs[rows]`` (default all rows); restarts their accumulation."""
        obs = self._check(obs)
        if obs.shape[0] != self.n:
            raise ValueError(f"got {obs.shape[0]} observations, but reset() was called with {self.n}")
        rows = np.arange(self.n, dtype=np.int64) if rows is None else np.asarray(rows, dtype=np.int64)
        self._run(obs, rows)
        return self._out[rows].astype(np.float32)
