"""Dual-quaternion pose-following (the paper's law, eqs. 8–10, Theorems 1–2) and pose-tracking [22].

Derivation (with the inertial-frame dual twist ``ω̂ = [0, ω_w] + ε[0, ṗ + p × ω_w]``)
----------------------------------------------------------------------------------
Let ``X = Ad_{q̂_e} ω̂_d(θ)``, so that ``ω̂_e = ω̂ − θ̇ X`` (eq. 15b; ``ω̂_d* = −ω̂_d``).
With ``q̂̇_e = ½ ω̂_e ∘ q̂_e`` (eq. 7a) the derivative of the adjoint is

    d/dt X = ½(ω̂_e ∘ X − X ∘ ω̂_e) + θ̇ Ad_{q̂_e} ω̂_d′ = ω̂_e × X + θ̇ Ad_{q̂_e} ω̂_d′

(``×`` the dual cross product). This is the bracket (7d) written with the
conjugates in the right places -- the printed (7d) has ``q̂_e`` where
``q̂_e*`` belongs. Hence

    ω̂̇_e = F̂ + Û − θ̈ X − θ̇ (ω̂_e × X) − θ̇² Ad_{q̂_e} ω̂_d′          (7c–d)

and the feedforward (9) plus feedback (10) are

    Û = −F̂ + U_θ X + θ̇ (ω̂_e × X) + θ̇² Ad_{q̂_e} ω̂_d′ − 2 k̂p ⊙ ln(λ q̂_e) − k̂v ⊙ ω̂_e

giving ``ω̂̇_e = −2 k̂p ⊙ ln(λ q̂_e) − k̂v ⊙ ω̂_e`` when ``θ̈ = U_θ``. The damping
acts on the twist *error* ``ω̂_e`` (as in [22]); the printed (10) has ``ω̂``.
``λ = +1`` if the scalar part of the rotation of ``q̂_e`` is ``≥ 0``, else ``−1``.

Plant terms (12d), all in the world frame: ``F̂ = a + ε(p × a + ṗ × ω_w + g)`` with
``a = −R J⁻¹(ω × Jω)`` (the sign of (12d)'s ``a`` is a known slip: (1b) gives
a minus), and ``Û = J_w⁻¹τ_w + ε(f/m + p × J_w⁻¹τ_w)``. So from ``Û = u_r + ε u_d``:
``τ = J Rᵀ u_r`` (body frame) and ``f = m (u_d − p × u_r)`` (world frame).

Gravity (the env's ``gravity`` option): the dual part of ω̂̇ (12c) holds ``p̈``,
and ``m p̈ = f + m g`` puts ``g`` into the state-determined part, ``F̂``'s dual
part (:func:`pf_gym.model.dynamics.dual_drift`, the one owner of eq. 12d). The
feedforward ``−F̂`` of (9) cancels it like every other known term, which in
``f = m (u_d − p × u_r)`` is the hover force ``−m g``; the closed loop is then
the designed one with gravity on (``tests/baselines/test_baselines.py`` checks it by
finite differences). :func:`plant_terms` evaluates ``F̂`` from the nominal
model of a :data:`~baselines.base.LAW_PARAMS` record; other laws reuse it.

Pose-parameter law ``U_θ``: Theorem 2 ``−kθ(θ̇ − θ_vd(θ)) + θ̇ θ_vd′(θ)`` for a
θ-profile, eq. (11) ``−kθ(θ̇ − θ_vd(δ))`` for a δ-profile, or a user law
(Theorem 1). Pose-tracking [22] is the same law with ``θ̇ = 1/T``, ``θ̈ = 0``.

Reference rates: the env measures the error against the reference *table*
(cubic-Hermite interpolants of ``p_d, p_d′, q_d, ω_d, …``), so the
feedforward must use the θ-derivatives of the interpolants it is compared
with: ``p_d″ = ∂θ`` of the ``p_d′`` interpolant and ``ω_d′ = ∂θ`` of the ``ω_d``
interpolant (:func:`pf_gym.model.references.table.eval_consistent`), not the table's separately interpolated
``p_d″``/``ω_d′`` channels. Away from spline knots both agree to ~1e-7 of
scale; across a knot of "spatial", where ``ω_d′`` jumps, the ``ω_d′`` channel is
smeared over a grid interval and its integral misses the change of ``ω_d`` by
~``½ h Δ`` (``h`` the grid step, ``Δ`` the jump): each knot then kicks the
closed loop, leaving a dt-independent pose error of ~1e-2 on study 2. The
derivative of the ``ω_d`` interpolant integrates to it exactly
(``tests/baselines/test_baselines.py`` checks both the integral and the resulting
``O(dt)`` residual).

Sampled control: the env holds the action over each period ``dt``, so the
cancellation is exact only at the sampling instants, leaving an ``O(dt)``
residual on curved paths. ``lookahead=0.5`` evaluates the law at the state
predicted half a period ahead (one Euler step of the plant under the
un-shifted action), which reduces the residual to ``O(dt²)`` -- except for the
kick a jump of ``ω_d′`` (a spline knot) inside a period still gives, which is
``O(dt)`` and dominates at large ``dt``. Measured on "spatial", fast profile,
largest ‖p_e‖: 2.8e-3 m (lookahead 0) vs 1.9e-4 m (0.5) at dt = 1e-3, and
1.3e-3 vs 2.0e-5 at dt = 5e-4 (``experiments/bench_controllers.py``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from baselines.base import CompiledController, dual_gain, law_params
from baselines.profiles import LAW_MODE, MODE_CLOCK, theta_law
from pf_gym._validate import boolean, finite_number, shown
from pf_gym.algebra.compiled import NJIT, NJIT_NORC, dq_translation, dv_Ad, dv_cross, matvec, qrot_inv, vcross, vscale, vsub
from pf_gym.envs import plant_of
from pf_gym.envs.loop import predict_rows
from pf_gym.model.dynamics import NX, THETA, THETA_DOT, X_P, X_Q, X_V, X_W, body_rhs, dual_drift, input_parts, state_parts
from pf_gym.model.errors import body_error, lambda_log, ref_parts, ref_twists
from pf_gym.model.references.table import NCH, eval_consistent


@nb.njit(**NJIT_NORC)
def plant_terms(p, v, q, wb, c):
    """``F̂ = (a, b)`` of eq. (12d) with gravity (world frame) from the nominal model in the :data:`LAW_PARAMS` record ``c``."""
    return dual_drift(p, v, q, wb, c.J, c.Jinv, (c.gravity[0], c.gravity[1], c.gravity[2]))


@nb.njit(**NJIT_NORC)
def dq_law_core(x, r, c, uext, out, seen):
    """:func:`dq_law_body` given ``seen = body_error(x, r)`` (the error the env computed for the observation).

    Compiled once and called by both :func:`dq_law_body` and :func:`dq_law_row` (not inlined into each).
    """
    p, v, q, wb, _, thd = state_parts(x)
    er, ed, wea, web, xa, xb = seen
    pd, dpd, ddpd, qd, wd, dwd = ref_parts(r)
    twd, dtwd = ref_twists(pd, dpd, ddpd, wd, dwd)
    u_th = theta_law(x, r, c.law, c.k_theta, uext)
    _, lr = lambda_log(er, c.lambda_switch)
    pe = dq_translation(er, ed)
    J = c.J
    kp = c.kp
    kv = c.kv
    fa, fb = plant_terms(p, v, q, wb, c)  # F̂ (12d), world frame, gravity included
    ca, cb = dv_cross(wea, web, xa, xb)
    aa, ab = dv_Ad(er, ed, dtwd[0], dtwd[1])
    th2 = thd * thd

    def ua_k(k):
        return -fa[k] + u_th * xa[k] + thd * ca[k] + th2 * aa[k] - 2.0 * kp[1 + k] * lr[k] - kv[1 + k] * wea[k]

    def ub_k(k):
        return -fb[k] + u_th * xb[k] + thd * cb[k] + th2 * ab[k] - 2.0 * kp[5 + k] * 0.5 * pe[k] - kv[5 + k] * web[k]

    ua = (ua_k(0), ua_k(1), ua_k(2))  # tuples, not lists: nothing is allocated
    ub = (ub_k(0), ub_k(1), ub_k(2))
    tau = matvec(J, qrot_inv(q, ua))
    f = vscale(c.mass, vsub(ub, vcross(p, ua)))
    write_action(out, f, tau, u_th)


@nb.njit(**NJIT_NORC)
def dq_law_body(x, r, c, uext, out):
    """The pose-following law (module docstring) for one state row; writes ``[f, τ, θ̈]`` to ``out``.

    ``r`` is the knot-consistent table evaluation at the row's θ, ``c`` a
    :data:`~baselines.base.LAW_PARAMS` record.
    """
    dq_law_core(x, r, c, uext, out, body_error(x, r))


@nb.njit(**NJIT_NORC)
def dq_law_row(x, r, c, uext, out, data, seen, r2, xm):
    """The row law (:mod:`pf_gym.envs.loop`) of pose-following and pose-tracking: the law, then the optional lookahead."""
    dq_law_core(x, r, c, uext, out, seen)
    if c.lookahead_dt > 0.0:
        predict_half_step(x, out, c, c.lookahead_dt, xm)
        if c.law[LAW_MODE] == MODE_CLOCK:
            xm[THETA_DOT] = x[THETA_DOT]
        eval_consistent(data, c.theta0, c.h, xm[THETA], r2)
        dq_law_body(xm, r2, c, uext, out)


@nb.njit(inline="always")
def write_action(out, f, tau, theta_ddot):
    """``out = [f, τ, θ̈]`` (the input layout of :mod:`pf_gym.model.dynamics`)."""
    for k in range(3):
        out[k] = f[k]
        out[3 + k] = tau[k]
    out[6] = theta_ddot


@nb.njit(**NJIT_NORC)
def predict_half_step(x, u, c, dt, xm):
    """``xm = x + dt · ẋ(x, u)`` (explicit Euler, ``q`` renormalised) -- the lookahead predictor, gravity included."""
    _, v, q, w, _, thd = state_parts(x)
    f, tau, thdd = input_parts(u)
    dp, dv, dq, dw, dth, dthd = body_rhs(v, q, w, thd, f, tau, thdd, 1.0 / c.mass, c.J, c.Jinv)
    for k in range(3):
        xm[X_P + k] = x[X_P + k] + dt * dp[k]
        xm[X_V + k] = x[X_V + k] + dt * (dv[k] + c.gravity[k])  # m v̇ = f + m g: the plant's gravity too
        xm[X_W + k] = x[X_W + k] + dt * dw[k]
    n = 0.0
    for k in range(4):
        xm[X_Q + k] = x[X_Q + k] + dt * dq[k]
        n += xm[X_Q + k] ** 2
    n = math.sqrt(n)
    for k in range(4):
        xm[X_Q + k] /= n
    xm[THETA] = x[THETA] + dt * dth
    xm[THETA_DOT] = x[THETA_DOT] + dt * dthd


@nb.njit(**NJIT)
def dq_law_batch(x, uext, out, data, prm):
    """:func:`dq_law_body` over the rows of ``x`` (N, ≥15), optionally with the lookahead (:func:`dq_law_row`).

    ``data`` is the reference table, ``prm`` a :data:`~baselines.base.LAW_PARAMS`
    record. Returns the index of the first row with a non-finite state (nothing
    is computed then), or −1.
    """
    return _dq_rows(x, uext, out, data, prm, np.empty(NCH), np.empty(NCH), np.empty(NX))


@nb.njit(**NJIT_NORC)
def _dq_rows(x, uext, out, data, prm, r, r2, xm):
    return predict_rows(dq_law_row, x, uext, out, data, prm, r, r2, xm)


class PoseFollowing(CompiledController):
    """Dual-quaternion pose-following (eqs. 8–10) with a velocity profile (Theorem 2, eq. 11).

    Parameters
    ----------
    env: the ``PoseFollowing-v0`` env (or vector env) it acts in; m, J and the
        reference are read from it.
    kp, kv: dual gains ``k̂p``, ``k̂v`` -- a scalar, ``(k_rot, k_trans)``, 6 or 8
        numbers, all positive; the three translational gains of ``kp`` must be
        equal (Theorem 1, condition i). Default 3 (the paper's).
    k_theta: ``kθ`` of the pose-parameter law. Default 1.
    profile: preset name (``slow``, ``fast``, ``sinusoidal``, ``progressive``,
        ``medium``, ``conservative``), a number (constant ``θ_vd``), a
        :class:`~baselines.profiles.Profile` or a callable ``θ ↦ θ_vd``.
        Default ``None``: the task's pace, the env's ``pace`` setting
        (:func:`baselines.profiles.task_pace`), and ``"fast"`` where the env sets none.
    theta_law: optional callable ``state (15,) -> θ̈`` overriding the profile
        (Theorem 1: it must keep ``θ̇ > 0``).
    lambda_switch: the λ switch of eq. (10). ``False`` is the paper's ablation
        (converges to ``+Î`` only).
    lookahead: fraction of the control period ahead at which the law is
        evaluated (0 = at the sample, the paper's; 0.5 = mid-step, see the module
        docstring).
    """

    #: the search space of a tuner: the gains, kθ and the velocity profile (a preset)
    tunable = {
        "kp": (0.1, 100.0, "log"),
        "kv": (0.1, 100.0, "log"),
        "k_theta": (0.1, 30.0, "log"),
        # None: the task's pace (rules_of(env).pace), the setting the other built-ins run at: without it a tuner
        # could only pick a preset, and on a task whose pace is none of them (saturated-track: 0.05) do worse
        # than the defaults
        "profile": [None, "slow", "fast", "sinusoidal", "progressive", "medium", "conservative"],
    }

    def __init__(
        self,
        env,
        kp=3.0,
        kv=3.0,
        k_theta: float = 1.0,
        profile=None,
        theta_law=None,
        lambda_switch: bool = True,
        lookahead: float = 0.0,
    ):
        super().__init__(env, profile=profile, k_theta=k_theta, theta_law=theta_law)
        if self.plant.timing_law is not None and not self.uses_clock:
            raise ValueError("pose-following drives θ itself; make the env without timing_law (or use 'pose-tracking')")
        self.kp = dual_gain(kp, "kp")
        if not (self.kp[5] == self.kp[6] == self.kp[7]):
            raise ValueError(f"kp: the three translational (dual) gains must be equal (Theorem 1, condition i), got {kp!r}")
        self.kv = dual_gain(kv, "kv")
        self.lambda_switch = boolean(lambda_switch, "lambda_switch")
        try:
            lookahead = finite_number(lookahead, "lookahead")
        except ValueError:
            raise ValueError(f"lookahead must be a number in [0, 1], got {shown(lookahead)}") from None
        if not 0.0 <= lookahead <= 1.0:
            raise ValueError(f"lookahead must lie in [0, 1], got {lookahead!r}")
        self.lookahead = lookahead
        self._prm = law_params(
            self.plant,
            kp=self.kp,
            kv=self.kv,
            k_theta=self.k_theta,
            law=self._law,
            lambda_switch=self.lambda_switch,
            lookahead_dt=self.lookahead * self.plant.dt,
        )

    def _kernel_call(self, x, uext, out):
        return self._compiled(dq_law_batch, x, uext, out, self.plant.table.data, self._prm)

    def __repr__(self):
        return f"PoseFollowing(profile={self.profile!r}, lambda_switch={self.lambda_switch}, lookahead={self.lookahead})"


class PoseTracking(PoseFollowing):
    """Dual-quaternion pose-tracking of Wang & Yu [22] on the time reference ``θ(t) = θ0 + t/T``.

    The same feedback-linearising law with ``θ̇ = 1/T`` and ``θ̈ = 0``; the env must
    be made with ``timing_law=T`` (it drives θ by the clock).
    """

    uses_clock = True
    #: the gains only: the timing law's T is the scenario's (the comparison stays the paper's)
    tunable = {"kp": (0.1, 100.0, "log"), "kv": (0.1, 100.0, "log")}

    def __init__(self, env, kp=3.0, kv=3.0, lambda_switch: bool = True, lookahead: float = 0.0):
        if plant_of(env).timing_law is None:
            raise ValueError("pose-tracking needs an env made with timing_law=T (the duration T in seconds)")
        super().__init__(env, kp=kp, kv=kv, profile=None, lambda_switch=lambda_switch, lookahead=lookahead)

    def __repr__(self):
        return f"PoseTracking(T={self.plant.timing_law}, lambda_switch={self.lambda_switch})"
