"""Model predictive contouring control (MPCC) of the augmented rigid body (eq. 4), solved by acados SQP-RTI.

θ is a state with its own input θ̈; the cost trades contour and lag error
against progress along the path; the actuator limits are hard constraints and
the task's tube a soft one (:mod:`baselines.mpcc.ocp` has the OCP;
``docs/mpc.md`` derives it and gives the measurements behind the solver).
"""

from __future__ import annotations

import math

import numpy as np

from pf_gym._validate import boolean, float_array, integer, shown
from pf_gym._validate import positive_number as positive
from pf_gym.envs import plant_of, rules_of
from pf_gym.model.dynamics import NU, NX, THETA, THETA_DOT
from pf_gym.model.plant import Plant
from pf_gym.model.references.table import DDP, DP, NCH, Q, W, eval_many
from pf_gym.model.references.table import P as TP

#: acados status codes that are a usable iterate (0 success; 2 the iteration cap of a full SQP)
_OK = (0, 2)


def _nonneg(value, name):
    v = float_array(value)
    if v is None or v.shape != () or not math.isfinite(float(v)) or float(v) < 0.0:
        raise ValueError(f"{name} must be a finite number >= 0, got {shown(value)}")
    return float(v)


class MPCC:
    """Model predictive contouring control (Lam et al. 2010, Liniger et al. 2015, Romero et al. 2022) on eq. (4).

    Every ``decision_period`` env steps an SQP-RTI iteration (one Gauss-Newton QP,
    HPIPM) of the OCP of :mod:`baselines.mpcc.ocp` is solved from the observed
    state, over ``steps`` shooting intervals covering ``horizon`` seconds, with
    the nominal plant of :func:`pf_gym.envs.plant_of` (never the simulated
    body's mismatch); in between, the plan's input for the current shooting
    interval is applied. The first decision of an episode runs
    ``warmup_iterations`` iterations.

    Failure handling: a solve whose acados status is not 0 (or 2) is counted in
    ``solver_failures`` and its result discarded; the controller then follows its
    previous plan shifted by one shooting interval (the last input repeated), and
    warm-starts the next solve from it; with no previous plan it commands the
    hover wrench. The commanded action is always projected onto the env's box
    and norm limits (``input_projections`` counts the actions it moved by more
    than 1e-9), so the plant clips nothing.

    Parameters
    ----------
    horizon, steps : float, int
        Prediction horizon (s) and shooting intervals (default 1 s, 20).
    rk_substeps : int
        RK4 steps per shooting interval in the prediction (default 1).
    decision_period : int
        Env steps between solves (default 5: 10 ms at Δt = 2 ms).
    w_contour, w_lag, w_attitude : float
        Weights of ``‖e_c‖²`` (1/m²), ``e_l²`` and the attitude error.
    w_progress, v_ref : float
        The progress term ``w_progress (v_s − v_ref)²``: reward for the speed
        ``v_s`` along the path (m/s) up to ``v_ref``.
    w_input, w_rate : float
        Weights of the inputs and of the wrench's change per interval, each
        normalised by its limit.
    w_terminal : float
        Factor on the terminal stage's error and progress weights.
    tube_margin : float
        The soft tube constraint ``‖p − p_d(θ)‖ ≤ tube_margin · tube_radius``
        (tasks with a tube).
    w_slack : float
        L2 weight of the tube slack (the L1 weight is its square root).
    warmup_iterations : int
        RTI iterations at the first decision of an episode.
    nlp_solver : str
        ``"SQP_RTI"`` (default: one QP per decision) or ``"SQP"`` (iterated to convergence; slower).
    solver_options : dict, optional
        acados solver options in place of the defaults (names and defaults in
        :data:`baselines.mpcc.ocp.SOLVER_OPTIONS`; ``experiments/bench_mpc.py --sweep`` measures them).
        They are part of the generated code's structure (a new build per set).
    verbose : bool
        Print the one-time build message.
    """

    #: the search space of a tuner
    tunable = {
        "w_contour": (1.0, 1e4, "log"),
        "w_lag": (1.0, 1e4, "log"),
        "w_progress": (0.1, 100.0, "log"),
        "v_ref": (0.5, 5.0, "linear"),
        "w_rate": (1e-3, 10.0, "log"),
    }
    #: one instance per episode (the plan is per-episode state)
    batched = False
    error_kind = "cartesian"
    name = "mpcc"

    def __init__(
        self,
        env,
        horizon: float = 1.0,
        steps: int = 20,
        rk_substeps: int = 1,
        decision_period: int = 5,
        w_contour: float = 2000.0,
        w_lag: float = 200.0,
        w_attitude: float = 10.0,
        w_progress: float = 5.0,
        v_ref: float = 2.5,
        w_input: float = 1e-2,
        w_rate: float = 0.1,
        w_terminal: float = 2.0,
        tube_margin: float = 0.8,
        w_slack: float = 1e4,
        warmup_iterations: int = 10,
        nlp_solver: str = "SQP_RTI",
        solver_options: dict | None = None,
        verbose: bool = True,
    ):
        from baselines.mpcc.solver import ocp_solver, require_mpc_extra

        self.plant: Plant = plant_of(env)
        self.rules = rules_of(env)  # the episode's tube: a soft constraint of the OCP
        self.horizon = positive(horizon, "horizon")
        self.steps = integer(steps, "steps", lo=2, hi=400)
        self.rk_substeps = integer(rk_substeps, "rk_substeps", lo=1, hi=50)
        self.decision_period = integer(decision_period, "decision_period", lo=1, hi=10**6)
        self.weights = {
            k: _nonneg(v, k)
            for k, v in dict(
                w_contour=w_contour, w_lag=w_lag, w_attitude=w_attitude, w_progress=w_progress, w_input=w_input, w_rate=w_rate
            ).items()
        }
        self.v_ref = positive(v_ref, "v_ref")
        self.w_terminal = _nonneg(w_terminal, "w_terminal")
        self.tube_margin = positive(tube_margin, "tube_margin")
        self.w_slack = positive(w_slack, "w_slack")
        self.warmup_iterations = integer(warmup_iterations, "warmup_iterations", lo=1, hi=1000)
        self.verbose = boolean(verbose, "verbose")
        if nlp_solver not in ("SQP_RTI", "SQP"):
            raise ValueError(
                f"nlp_solver must be 'SQP_RTI' (one QP per decision) or 'SQP' (iterated to convergence), got {nlp_solver!r}"
            )
        self.nlp_solver = nlp_solver
        require_mpc_extra(self.name)
        from baselines.mpcc import ocp as ocp_mod

        self._ocp = ocp_mod
        self.structure = ocp_mod.OcpStructure(
            self.steps, self.horizon, self.rk_substeps, self.error_kind, self.nlp_solver, ocp_mod.solver_options(solver_options)
        )
        self.solver = ocp_solver(self.structure, log=print if self.verbose else (lambda *_: None))
        self._interval = self.horizon / self.steps
        self._plant_par = self._plant_parameters()
        self._hover = self.plant.hover_action
        self._configure()
        self.reset()

    # -- setup -------------------------------------------------------------------------------------------
    def _plant_parameters(self) -> np.ndarray:
        o = self._ocp
        par = np.zeros(o.NPAR)
        par[o.PAR_MASS] = self.plant.mass
        par[o.PAR_J : o.PAR_J + 9] = self.plant.inertia.reshape(-1)
        par[o.PAR_JINV : o.PAR_JINV + 9] = self.plant.inertia_inv.reshape(-1)
        par[o.PAR_G : o.PAR_G + 3] = self.plant.gravity
        r = self.rules.tube_radius
        # no tube: a 100 m one, which never binds (a huge radius would make the lower bound of the row, below, infeasible)
        par[o.PAR_TUBE_R2] = (self.tube_margin * r) ** 2 if r is not None else 1e4
        return par

    def _configure(self):
        """Weights, references, bounds and slack penalties: all runtime values of the generated solver."""
        o, s, w = self._ocp, self.solver, self.weights
        high = self.plant.action_high
        wdiag = np.zeros(o.NY)
        wdiag[o.Y_EC : o.Y_EC + 3] = w["w_contour"]
        wdiag[o.Y_EL] = w["w_lag"]
        wdiag[o.Y_ER : o.Y_ER + 3] = w["w_attitude"]
        wdiag[o.Y_VS] = w["w_progress"]
        wdiag[o.Y_U : o.Y_U + NU] = w["w_input"] / high**2
        wdiag[o.Y_DU : o.Y_DU + 6] = w["w_rate"] / high[:6] ** 2
        yref = np.zeros(o.NY)
        yref[o.Y_VS] = self.v_ref
        yref[o.Y_U : o.Y_U + NU] = self._hover
        # acados integrates the stage cost over the interval (weights scaled by Δ), the terminal one not
        wdiag_e = self.w_terminal * wdiag[: o.NY_E] * self._interval
        fl, tl = self.plant.force_norm_limit, self.plant.torque_norm_limit
        # without a norm limit the box bounds the norm: ‖f‖² ≤ 3 F_box² never binds
        uh = np.array(
            [fl**2 if fl is not None else 3.0 * high[0] ** 2 + 1.0, tl**2 if tl is not None else 3.0 * high[3] ** 2 + 1.0, 0.0]
        )
        # ‖e‖² − r² ≥ −r² always: a lower bound just below it never binds (a huge one slows the interior-point QP)
        lh = np.array([-1.0, -1.0, -self._plant_par[o.PAR_TUBE_R2] - 1.0])
        #: the runtime values, also read by the CasADi formulations of experiments/bench_mpc.py
        self.values = dict(
            W=np.diag(wdiag), yref=yref, W_e=np.diag(wdiag_e), yref_e=yref[: o.NY_E], lbu=-high, ubu=high, lh=lh, uh=uh
        )
        self.values |= dict(zu=math.sqrt(self.w_slack), Zu=self.w_slack)
        for k in range(self.steps):
            s.cost_set(k, "W", np.diag(wdiag))
            s.cost_set(k, "yref", yref)
            s.constraints_set(k, "lbu", -high)
            s.constraints_set(k, "ubu", high)
            s.constraints_set(k, "uh", uh)
            s.constraints_set(k, "lh", lh)
            s.cost_set(k, "zl", np.zeros(1))
            s.cost_set(k, "Zl", np.zeros(1))
            s.cost_set(k, "zu", np.array([math.sqrt(self.w_slack)]))
            s.cost_set(k, "Zu", np.array([self.w_slack]))
        s.cost_set(self.steps, "W", np.diag(wdiag_e))
        s.cost_set(self.steps, "yref", yref[: o.NY_E])

    # -- protocol ----------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the plan and clear :meth:`episode_stats`."""
        self._times, self._iters, self._status = [], [], []
        self._failures = 0
        self._projections = 0
        self._slack_max = 0.0
        self._new_episode()

    def _new_episode(self):
        self._plan_u = None
        self._plan_x = None
        self._since = 0
        self._uprev = self._hover[:6].copy()
        self._first = True

    def episode_stats(self) -> dict:
        """Solver statistics of the decisions since :meth:`reset`.

        ``solve_time_ms_p50/p99/max`` (acados' own ``time_tot`` per decision),
        ``solver_failures`` (decisions whose status was not 0), ``solver_iterations_mean``
        (QP iterations per decision), ``decisions``, ``input_projections`` and
        ``tube_slack_max`` (m², the largest slack of the soft tube constraint in a solution);
        ``input_projections`` counts the *actions* the final projection moved.
        """
        t = np.asarray(self._times) * 1e3
        q = (lambda p: float(np.percentile(t, p))) if t.size else (lambda p: float("nan"))
        return {
            "solve_time_ms_p50": q(50),
            "solve_time_ms_p99": q(99),
            "solve_time_ms_max": float(t.max()) if t.size else float("nan"),
            "solver_failures": int(self._failures),
            "solver_iterations_mean": float(np.mean(self._iters)) if self._iters else float("nan"),
            "decisions": len(self._times),
            "input_projections": int(self._projections),
            "tube_slack_max": float(self._slack_max),
        }

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3's interface: the action ``[f, τ, θ̈]`` (7,) for one observation (the state is ``obs[:15]``)."""
        obs = float_array(observation)
        if obs is None or obs.ndim not in (1, 2) or obs.shape[-1] < NX or (obs.ndim == 2 and obs.shape[0] != 1):
            raise ValueError(
                f"observation must be real numbers of shape (obs_dim,) or (1, obs_dim) with obs_dim >= {NX} "
                f"(one episode per {type(self).__name__}), got {shown(observation)}"
            )
        single = obs.ndim == 1
        x = np.array(obs.reshape(-1)[:NX], dtype=np.float64)
        if not np.all(np.isfinite(x)):
            raise ValueError(f"observation must be finite, got {x.tolist()}")
        if episode_start is not None and bool(np.any(episode_start)):
            self._new_episode()
        if self._plan_u is None or self._since >= self.decision_period:
            self._decide(x)
        j = min(int(self._since * self.plant.dt / self._interval + 1e-9), self.steps - 1)
        self._since += 1
        u = self._project(self._plan_u[j])
        self._uprev = u[:6].copy()
        return (u if single else u[None]), state

    # -- one decision ------------------------------------------------------------------------------------
    def _theta_guess(self, x: np.ndarray) -> np.ndarray:
        """``θ̄_k`` at the shooting nodes: the previous plan's θ at the new nodes' times, else constant speed."""
        tk = np.arange(self.steps + 1) * self._interval
        if self._plan_x is None:
            return x[THETA] + max(x[THETA_DOT], 0.0) * tk
        elapsed = self._since * self.plant.dt
        old_t = np.arange(self.steps + 1) * self._interval
        th = np.interp(elapsed + tk, old_t, self._plan_x[:, THETA])
        beyond = elapsed + tk > old_t[-1]
        th[beyond] += self._plan_x[-1, THETA_DOT] * (elapsed + tk[beyond] - old_t[-1])
        return th - th[0] + x[THETA]

    def _stage_parameters(self, theta_bar: np.ndarray) -> np.ndarray:
        o, ref = self._ocp, self.plant.table
        thc = np.clip(theta_bar, ref.theta0, ref.thetaf)
        r = np.empty((thc.size, NCH))
        eval_many(ref.data, ref.theta0, ref.h, thc, r)
        par = np.tile(self._plant_par, (thc.size, 1))
        par[:, o.PAR_THETA_BAR] = thc
        par[:, o.PAR_PD : o.PAR_PD + 3] = r[:, TP : TP + 3]
        par[:, o.PAR_DPD : o.PAR_DPD + 3] = r[:, DP : DP + 3]
        par[:, o.PAR_DDPD : o.PAR_DDPD + 3] = r[:, DDP : DDP + 3]
        par[:, o.PAR_QD : o.PAR_QD + 4] = r[:, Q : Q + 4]
        par[:, o.PAR_WD : o.PAR_WD + 3] = r[:, W : W + 3]
        return par

    def _warm_start(self, x: np.ndarray, theta_bar: np.ndarray):
        s = self.solver
        xa = np.r_[x, self._uprev]
        if self._plan_x is None:
            for k in range(self.steps + 1):
                xk = xa.copy()
                xk[THETA] = theta_bar[k]
                s.set(k, "x", xk)
                if k < self.steps:
                    s.set(k, "u", self._hover)
            return
        shift = int(self._since * self.plant.dt / self._interval + 1e-9)
        if shift > 0:
            idx = np.minimum(np.arange(self.steps + 1) + shift, self.steps)
            for k in range(self.steps + 1):
                s.set(k, "x", self._plan_x[idx[k]])
                if k < self.steps:
                    s.set(k, "u", self._plan_u[min(k + shift, self.steps - 1)])

    def _decide(self, x: np.ndarray):
        s = self.solver
        theta_bar = self._theta_guess(x)
        self._warm_start(x, theta_bar)
        xa = np.r_[x, self._uprev]
        s.set(0, "lbx", xa)
        s.set(0, "ubx", xa)
        iterations = self.warmup_iterations if self._first and self.nlp_solver == "SQP_RTI" else 1
        status, t_tot, qp_it = 0, 0.0, 0
        for it in range(iterations):
            par = self._stage_parameters(theta_bar)
            for k in range(self.steps + 1):
                s.set(k, "p", par[k])
            status = s.solve()
            t_tot += s.get_stats("time_tot")
            qp_it += int(np.sum(s.get_stats("qp_iter")))
            if status not in _OK:
                break
            if it + 1 < iterations:
                theta_bar = np.array([s.get(k, "x")[THETA] for k in range(self.steps + 1)])
        self._times.append(t_tot)
        self._iters.append(qp_it)
        self._status.append(status)
        if status in _OK:
            self._plan_u = np.array([s.get(k, "u") for k in range(self.steps)])
            self._plan_x = np.array([s.get(k, "x") for k in range(self.steps + 1)])
            slack = max(float(np.max(s.get(k, "su"))) for k in range(1, self.steps))
            self._slack_max = max(self._slack_max, slack)
        else:
            self._failures += 1
            self._fallback(x)
        self._since = 0
        self._first = False

    def _fallback(self, x: np.ndarray):
        """The previous plan shifted by one interval (the last input repeated); hover without one. Re-seeds the iterate."""
        s = self.solver
        if self._plan_u is None:
            self._plan_u = np.tile(self._hover, (self.steps, 1))
            self._plan_x = np.tile(np.r_[x, self._uprev], (self.steps + 1, 1))
        else:
            self._plan_u = np.vstack([self._plan_u[1:], self._plan_u[-1:]])
            self._plan_x = np.vstack([self._plan_x[1:], self._plan_x[-1:]])
        for k in range(self.steps + 1):
            s.set(k, "x", self._plan_x[k])
            if k < self.steps:
                s.set(k, "u", self._plan_u[k])

    def _project(self, u: np.ndarray) -> np.ndarray:
        """``u`` inside the env's box and norm limits (box clip, then each of ``f``, ``τ`` scaled to its norm limit)."""
        p = self.plant
        out = np.clip(u, -p.action_high, p.action_high)
        for sl, lim in ((slice(0, 3), p.force_norm_limit), (slice(3, 6), p.torque_norm_limit)):
            if lim is not None:
                n = float(np.linalg.norm(out[sl]))
                if n > lim:
                    out[sl] *= lim / n * (1.0 - 1e-12)
        if not np.all(np.isfinite(out)):
            out = self._hover.copy()
        if float(np.max(np.abs(out - u))) > 1e-9:
            self._projections += 1
        return out

    def __repr__(self):
        return f"{type(self).__name__}(steps={self.steps}, horizon={self.horizon:g}, decision_period={self.decision_period})"
