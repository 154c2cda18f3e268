"""The one optimal control problem of :mod:`baselines.mpcc`: symbols, dynamics, errors and its acados description.

Everything here is CasADi (imported by the caller: this module is only imported
once the ``mpc`` extra is known to be present).

The OCP (``docs/mpc.md`` derives it)
------------------------------------
State ``x = [p, ṗ, q, ω, θ, θ̇, u_prev]`` (21): the augmented state of eq. (4)
(15, the layout of :mod:`pf_gym.model.dynamics`) and the previous wrench
``u_prev = [f, τ]`` (6), so that input rates can be penalised. Input
``u = [f, τ, θ̈]`` (7). Dynamics: eq. (4) with the *nominal* mass, inertia and
gravity, integrated by the same classical RK4 as the env (``M`` substeps per
shooting interval ``Δ = T / N``, ``q`` renormalised after each substep), and
``u_prev⁺ = [f, τ]``.

The reference enters through per-stage parameters: at the predicted pose
parameter ``θ̄_k`` (the previous plan, shifted) the env's reference table gives
``p_d, p_d′, p_d″, q_d, ω_d``, and with ``δ = θ − θ̄_k``::

    p_d(θ) = p_d + p_d′ δ + ½ p_d″ δ²,   p_d′(θ) = p_d′ + p_d″ δ,   q_d(θ) ∝ q_d + ½ δ [0, ω_d] ∘ q_d

(a second-order expansion of the table, exact in value and slope at ``θ̄_k``;
differentiable in θ, re-centred at every decision, as in Liniger et al. 2015).

Errors (``t = p_d′(θ)/‖p_d′(θ)‖`` the unit tangent, ``e = p − p_d(θ)``):

* ``"cartesian"`` (``mpcc``): lag ``e_l = tᵀ e``, contour ``e_c = e − e_l t``,
  attitude ``e_R = vec(q_d(θ)* ∘ q)``;
* ``"dual-quaternion"`` (``dq-mpcc``): the pose error in the reference frame
  ``x̂_e = x̂_d(θ)* ∘ x̂`` and its SE(3) logarithm ``[φ, ρ]`` (``φ`` the rotation
  vector of ``r_e = q_d* ∘ q``, ``ρ = V(φ)⁻¹ R_dᵀ e``); lag and contour are the
  components of ``ρ`` along and across the tangent in the reference frame
  ``R_dᵀ t``, and the attitude error is ``½ φ`` (the real part of ``log x̂_e``).

Residuals of the least-squares cost (weights ``W`` and references ``y_ref`` are
runtime values, so tuning never regenerates code)::

    y = [e_c (3), e_l, e_R (3), v_s, u (7), [f, τ] − u_prev (6)]     v_s = θ̇ ‖p_d′(θ̄)‖  (m/s)

``w_prog (v_s − v_ref)²`` is the progress term: a reward ``2 w_prog v_ref v_s``
for speed along the path with a convex ``w_prog v_s²``. Constraints: the input
box (runtime bounds), ``θ̇ ≥ 0``, ``h = [‖f‖², ‖τ‖², ‖e‖² − r²] ≤ [F², T², 0]``
with the tube row soft (an L1 + L2 penalised slack).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import casadi as ca

from pf_gym.model.dynamics import NU, NX

#: the extra states: the previous wrench [f, τ]
NPREV = 6
NXA = NX + NPREV
#: per-stage parameters (offsets)
PAR_THETA_BAR, PAR_PD, PAR_DPD, PAR_DDPD, PAR_QD, PAR_WD = 0, 1, 4, 7, 10, 14
PAR_MASS, PAR_J, PAR_JINV, PAR_G, PAR_TUBE_R2 = 17, 18, 27, 36, 39
NPAR = 40
#: the residual layout of the stage cost
Y_EC, Y_EL, Y_ER, Y_VS, Y_U, Y_DU = 0, 3, 4, 7, 8, 15
NY = 21
NY_E = 8
#: the rows of the nonlinear constraint h
H_FORCE, H_TORQUE, H_TUBE = 0, 1, 2
NH = 3
ERROR_KINDS = ("cartesian", "dual-quaternion")
#: the acados solver options a caller may set (``solver_options`` of the controllers), with their defaults here
SOLVER_OPTIONS = {
    "qp_solver": "PARTIAL_CONDENSING_HPIPM",
    "qp_solver_cond_N": None,  # None: N // 4
    "hpipm_mode": "SPEED_ABS",  # measured: 2.6-5x fewer QP iterations than BALANCE, the same closed loop (docs/mpc.md)
    "qp_solver_iter_max": 50,
    "qp_solver_warm_start": 1,
    "qp_tol": None,  # None: acados' default
    "levenberg_marquardt": 1e-6,
    "hessian_approx": "GAUSS_NEWTON",
    "nlp_solver_max_iter": 50,
}


def solver_options(options) -> tuple:
    """``options`` (a mapping or ``None``) checked against :data:`SOLVER_OPTIONS`, as sorted ``(name, value)`` pairs."""
    options = dict(options or {})
    bad = sorted(set(options) - set(SOLVER_OPTIONS))
    if bad:
        raise ValueError(f"solver_options has unknown names {bad}; expected some of {sorted(SOLVER_OPTIONS)}")
    return tuple(sorted(options.items()))


@dataclass(frozen=True)
class OcpStructure:
    """What fixes the generated code (everything else -- weights, bounds, plant values -- is set at runtime)."""

    N: int
    horizon: float
    rk_substeps: int
    error_kind: str
    nlp_solver: str = "SQP_RTI"
    #: acados solver options that replace the defaults of :func:`acados_ocp`, as sorted ``(name, value)`` pairs
    options: tuple = ()

    def key(self, version: str) -> str:
        """The cache key: the package version and a hash of this structure and of this module's source."""
        src = Path(__file__).read_bytes()
        blob = json.dumps({"structure": asdict(self), "casadi": ca.__version__, "source": hashlib.sha256(src).hexdigest()})
        return f"{version}-{hashlib.sha256(blob.encode()).hexdigest()[:16]}"


# --- quaternion helpers (wxyz) ---------------------------------------------------------------------------
def qmul(a, b):
    """Hamilton product of two wxyz quaternions (CasADi column vectors)."""
    aw, av = a[0], a[1:4]
    bw, bv = b[0], b[1:4]
    return ca.vertcat(aw * bw - ca.dot(av, bv), aw * bv + bw * av + ca.cross(av, bv))


def qconj(a):
    return ca.vertcat(a[0], -a[1:4])


def qrot_matrix(q):
    """``R(q)`` (body → world) of a unit quaternion."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def skew(v):
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))


# --- dynamics (eq. 4) ------------------------------------------------------------------------------------
def rhs(x, u, mass, J, Jinv, g):
    """``ẋ`` of eq. (4) for the 15 physical states: ``ṗ = v, v̇ = f/m + g, q̇ = ½ q ∘ [0, ω], ω̇ = J⁻¹(τ − ω × Jω)``."""
    v, q, w, thd = x[3:6], x[6:10], x[10:13], x[14]
    f, tau, thdd = u[0:3], u[3:6], u[6]
    dq = 0.5 * qmul(q, ca.vertcat(0, w))
    dw = Jinv @ (tau - ca.cross(w, J @ w))
    return ca.vertcat(v, f / mass + g, dq, dw, thd, thdd)


def rk4_step(x, u, h, substeps, mass, J, Jinv, g):
    """``substeps`` classical RK4 steps of length ``h / substeps``, ``q`` renormalised after each (as :func:`pf_gym.model.dynamics.rk4_body`)."""
    hs = h / substeps
    for _ in range(substeps):
        k1 = rhs(x, u, mass, J, Jinv, g)
        k2 = rhs(x + 0.5 * hs * k1, u, mass, J, Jinv, g)
        k3 = rhs(x + 0.5 * hs * k2, u, mass, J, Jinv, g)
        k4 = rhs(x + hs * k3, u, mass, J, Jinv, g)
        xn = x + hs / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        qn = xn[6:10] / ca.norm_2(xn[6:10])
        x = ca.vertcat(xn[0:6], qn, xn[10:])
    return x


def plant_parts(par):
    """``(mass, J, J⁻¹, g)`` from a stage's parameter vector."""
    mass = par[PAR_MASS]
    J = ca.reshape(par[PAR_J : PAR_J + 9], 3, 3).T  # stored row-major
    Jinv = ca.reshape(par[PAR_JINV : PAR_JINV + 9], 3, 3).T
    return mass, J, Jinv, par[PAR_G : PAR_G + 3]


# --- reference and errors --------------------------------------------------------------------------------
def reference_at(theta, par):
    """``(p_d(θ), p_d′(θ), q_d(θ))`` from the second-order expansion about ``θ̄`` (module docstring)."""
    d = theta - par[PAR_THETA_BAR]
    pd, dpd, ddpd = par[PAR_PD : PAR_PD + 3], par[PAR_DPD : PAR_DPD + 3], par[PAR_DDPD : PAR_DDPD + 3]
    qd, wd = par[PAR_QD : PAR_QD + 4], par[PAR_WD : PAR_WD + 3]
    qth = qd + 0.5 * d * qmul(ca.vertcat(0, wd), qd)
    return pd + dpd * d + 0.5 * ddpd * d * d, dpd + ddpd * d, qth / ca.norm_2(qth)


def rotation_vector(r):
    """``φ = 2 log(λ r)``, the rotation vector of a unit quaternion in the hemisphere ``λ = sign(r_w)``; smooth at ``φ = 0``."""
    lam = ca.if_else(r[0] >= 0, 1.0, -1.0)
    w, v = lam * r[0], lam * r[1:4]
    s = ca.sqrt(ca.fmax(ca.dot(v, v), 1e-16))
    return 2.0 * ca.atan2(s, w) / s * v


def se3_left_jacobian_inv(phi):
    """``V(φ)⁻¹ = I − ½[φ]× + c(‖φ‖)[φ]×²``, ``c = (1 − (φ/2) cot(φ/2)) / φ²`` (series ``1/12 + φ²/720`` near 0)."""
    t2 = ca.dot(phi, phi)
    ts = ca.sqrt(ca.fmax(t2, 1e-6))
    exact = (1.0 - 0.5 * ts * ca.cos(0.5 * ts) / ca.sin(0.5 * ts)) / (ts * ts)
    c = ca.if_else(t2 < 1e-6, 1.0 / 12.0 + t2 / 720.0, exact)
    K = skew(phi)
    return ca.DM.eye(3) - 0.5 * K + c * (K @ K)


def errors(x, par, kind: str):
    """``(e_c, e_l, e_R, e)``: contour (3), lag, attitude (3) error and the Cartesian error ``p − p_d(θ)`` (module docstring)."""
    p, q, theta = x[0:3], x[6:10], x[13]
    pd, dpd, qd = reference_at(theta, par)
    t = dpd / ca.sqrt(ca.dot(dpd, dpd) + 1e-12)
    e = p - pd
    r_e = qmul(qconj(qd), q)
    if kind == "cartesian":
        el = ca.dot(t, e)
        return e - el * t, el, r_e[1:4], e
    if kind == "dual-quaternion":
        Rd = qrot_matrix(qd)
        phi = rotation_vector(r_e)
        rho = se3_left_jacobian_inv(phi) @ (Rd.T @ e)
        tr = Rd.T @ t
        el = ca.dot(tr, rho)
        return rho - el * tr, el, 0.5 * phi, e
    raise ValueError(f"error_kind must be one of {ERROR_KINDS}, got {kind!r}")


# --- the acados OCP --------------------------------------------------------------------------------------
def symbols():
    """The CasADi symbols ``(x, u, par)`` of the OCP (SX)."""
    return ca.SX.sym("x", NXA), ca.SX.sym("u", NU), ca.SX.sym("par", NPAR)


def discrete_dynamics(x, u, par, structure: OcpStructure):
    """``x⁺`` (21) over one shooting interval ``Δ = T/N``: RK4 of eq. (4) and ``u_prev⁺ = [f, τ]``."""
    mass, J, Jinv, g = plant_parts(par)
    dt = structure.horizon / structure.N
    xn = rk4_step(x[0:NX], u, dt, structure.rk_substeps, mass, J, Jinv, g)
    return ca.vertcat(xn, u[0:NPREV])


def step_function(structure: OcpStructure, dt: float, substeps: int) -> ca.Function:
    """``F(x15, u, par) -> x15⁺``: the OCP's integrator over ``dt`` (for checking it against the env's step)."""
    x, u, par = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("par", NPAR)
    mass, J, Jinv, g = plant_parts(par)
    return ca.Function("step", [x, u, par], [rk4_step(x, u, dt, substeps, mass, J, Jinv, g)])


def residuals(x, u, par, kind: str):
    """``(y, y_e, h)`` of the module docstring."""
    ec, el, er, e = errors(x, par, kind)
    dpd = par[PAR_DPD : PAR_DPD + 3]
    vs = x[14] * ca.sqrt(ca.dot(dpd, dpd))
    y_e = ca.vertcat(ec, el, er, vs)
    y = ca.vertcat(y_e, u, u[0:NPREV] - x[NX:NXA])
    h = ca.vertcat(ca.dot(u[0:3], u[0:3]), ca.dot(u[3:6], u[3:6]), ca.dot(e, e) - par[PAR_TUBE_R2])
    return y, y_e, h


def acados_ocp(structure: OcpStructure, name: str, export_dir: str, acados_template):
    """The :class:`AcadosOcp` of ``structure`` (placeholder numbers where the values are set at runtime)."""
    import numpy as np

    AcadosModel, AcadosOcp = acados_template.AcadosModel, acados_template.AcadosOcp
    x, u, par = symbols()
    y, y_e, h = residuals(x, u, par, structure.error_kind)
    model = AcadosModel()
    model.name = name
    model.x, model.u, model.p = x, u, par
    model.disc_dyn_expr = discrete_dynamics(x, u, par, structure)
    model.cost_y_expr = y
    model.cost_y_expr_e = y_e
    model.con_h_expr = h

    ocp = AcadosOcp()
    ocp.model = model
    ocp.code_export_directory = export_dir
    ocp.dims.N = structure.N  # this acados_template predates `solver_options.N_horizon`
    ocp.parameter_values = np.zeros(NPAR)
    ocp.cost.cost_type = "NONLINEAR_LS"
    ocp.cost.cost_type_e = "NONLINEAR_LS"
    ocp.cost.W = np.eye(NY)
    ocp.cost.W_e = np.eye(NY_E)
    ocp.cost.yref = np.zeros(NY)
    ocp.cost.yref_e = np.zeros(NY_E)
    big = 1e3  # placeholders: the controller sets the real bounds; a huge one slows the interior-point QP
    ocp.constraints.x0 = np.r_[np.zeros(6), 1.0, np.zeros(NXA - 7)]
    ocp.constraints.idxbu = np.arange(NU)
    ocp.constraints.lbu = -big * np.ones(NU)
    ocp.constraints.ubu = big * np.ones(NU)
    ocp.constraints.idxbx = np.array([14])  # θ̇ ≥ 0
    ocp.constraints.lbx = np.zeros(1)
    ocp.constraints.ubx = np.array([big])
    ocp.constraints.lh = np.array([-1.0, -1.0, -big])
    ocp.constraints.uh = np.array([big, big, 0.0])
    ocp.constraints.idxsh = np.array([H_TUBE])
    ocp.constraints.lsh = np.zeros(1)
    ocp.constraints.ush = np.zeros(1)
    ocp.cost.zl = np.zeros(1)
    ocp.cost.zu = np.ones(1)
    ocp.cost.Zl = np.zeros(1)
    ocp.cost.Zu = np.ones(1)

    o = ocp.solver_options
    o.tf = structure.horizon
    o.integrator_type = "DISCRETE"
    o.nlp_solver_type = structure.nlp_solver
    o.print_level = 0
    chosen = SOLVER_OPTIONS | {"qp_solver_cond_N": max(1, structure.N // 4)} | dict(structure.options)
    for name, value in chosen.items():
        if value is not None:
            setattr(o, name, value)
    return ocp
