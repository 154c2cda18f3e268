"""Solve times of the MPCC OCP (baselines.mpcc) with acados and with CasADi's own solvers, on saturated-track's plant.

    PYTHONPATH=$PWD python experiments/bench_mpc.py [--seconds 3] [--solvers acados-rti,acados-sqp,dq-rti,ipopt,sqp-qrqp]

Each row runs ``mpcc`` in closed loop from the same start (seed 1000000 of
``saturated-track``, decision period 5 steps = 10 ms), with the named solver
solving every decision, and prints the median / p99 / max solve time (ms) and
the mean iterations. acados rows report acados' own ``time_tot``; CasADi rows
the wall time of the ``nlpsol`` call (their own timers include the same work).
The CasADi formulations are the same OCP: the symbolic dynamics, residuals and
constraints of :mod:`baselines.mpcc.ocp`, the same runtime weights and bounds,
warm-started from the previous decision's solution (primal and dual).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

ENV = dict(
    reference="track", dt=2e-3, substeps=1, max_time=90.0, force_limit=1.5, torque_limit=0.08, tube_radius=0.3, arrival_radius=0.1
)
ROWS = {
    "acados-rti": ("mpcc", dict(nlp_solver="SQP_RTI")),
    "acados-rti-N40": ("mpcc", dict(nlp_solver="SQP_RTI", steps=40)),
    "acados-sqp": ("mpcc", dict(nlp_solver="SQP")),
    "dq-rti": ("dq-mpcc", dict(nlp_solver="SQP_RTI")),
    "ipopt": ("mpcc", dict(casadi="ipopt")),
    "sqp-qrqp": ("mpcc", dict(casadi="sqpmethod")),
    "fatrop": ("mpcc", dict(casadi="fatrop")),
}
#: ``--sweep``: acados solver options (``solver_options`` of the controllers) tried against the defaults, one at a time
SWEEP = {
    "defaults": {},
    "cond_N=1": dict(qp_solver_cond_N=1),
    "cond_N=2": dict(qp_solver_cond_N=2),
    "cond_N=10": dict(qp_solver_cond_N=10),
    "cond_N=N": dict(qp_solver_cond_N=20),
    "full-cond": dict(qp_solver="FULL_CONDENSING_HPIPM"),
    "hpipm=SPEED": dict(hpipm_mode="SPEED"),
    "hpipm=SPEED_ABS": dict(hpipm_mode="SPEED_ABS"),
    "hpipm=ROBUST": dict(hpipm_mode="ROBUST"),
    "warm_start=0": dict(qp_solver_warm_start=0),
    "warm_start=2": dict(qp_solver_warm_start=2),
    "qp_iter_max=15": dict(qp_solver_iter_max=15),
    "qp_tol=1e-4": dict(qp_tol=1e-4),
    "lm=1e-2": dict(levenberg_marquardt=1e-2),
    "exact-hessian": dict(hessian_approx="EXACT"),
    "SPEED_ABS+cond_N=10": dict(hpipm_mode="SPEED_ABS", qp_solver_cond_N=10),
    "SPEED_ABS+warm_start=2": dict(hpipm_mode="SPEED_ABS", qp_solver_warm_start=2),
    "SPEED_ABS+qp_tol=1e-4": dict(hpipm_mode="SPEED_ABS", qp_tol=1e-4),
}


class CasadiSolver:
    """The OCP of an :class:`~baselines.mpcc.mpcc.MPCC` as one CasADi NLP (multiple shooting), in place of its acados solver."""

    def __init__(self, ctrl, plugin: str):
        import casadi as ca

        from baselines.mpcc import ocp

        self.ctrl, self.plugin = ctrl, plugin
        N, v = ctrl.steps, ctrl.values
        x, u, p = ocp.symbols()
        y, y_e, h = ocp.residuals(x, u, p, ctrl.error_kind)
        f_dyn = ca.Function("f", [x, u, p], [ocp.discrete_dynamics(x, u, p, ctrl.structure)])
        f_y, f_ye, f_h = ca.Function("y", [x, u, p], [y]), ca.Function("ye", [x, p], [y_e]), ca.Function("h", [x, u, p], [h])
        X, U = ca.SX.sym("X", ocp.NXA, N + 1), ca.SX.sym("U", 7, N)
        S = ca.SX.sym("S", N)  # tube slack
        P = ca.SX.sym("P", ocp.NPAR, N + 1)
        X0 = ca.SX.sym("X0", ocp.NXA)
        W, W_e, dt = ca.DM(v["W"]), ca.DM(v["W_e"]), ctrl._interval
        J, g, lbg, ubg = 0, [X[:, 0] - X0], [0.0] * ocp.NXA, [0.0] * ocp.NXA
        for k in range(N):
            r = f_y(X[:, k], U[:, k], P[:, k]) - v["yref"]
            J += dt * ca.dot(r, W @ r) + v["zu"] * S[k] + v["Zu"] * S[k] ** 2
            g.append(f_dyn(X[:, k], U[:, k], P[:, k]) - X[:, k + 1])
            lbg += [0.0] * ocp.NXA
            ubg += [0.0] * ocp.NXA
            hk = f_h(X[:, k], U[:, k], P[:, k])
            g.append(ca.vertcat(hk[0], hk[1], hk[2] - S[k]))
            lbg += list(v["lh"])
            ubg += list(v["uh"])
        r = f_ye(X[:, N], P[:, N]) - v["yref_e"]
        J += ca.dot(r, W_e @ r)
        z = ca.vertcat(ca.vec(X), ca.vec(U), S)
        nlp = {"x": z, "p": ca.vertcat(ca.vec(P), X0), "f": J, "g": ca.vertcat(*g)}
        if plugin == "ipopt":
            opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.warm_start_init_point": "yes", "ipopt.max_iter": 100}
            opts |= {
                "ipopt.tol": 1e-6,
                "ipopt.mu_init": 1e-4,
                "ipopt.warm_start_bound_push": 1e-6,
                "ipopt.warm_start_mult_bound_push": 1e-6,
            }
            self.solver = ca.nlpsol("s", "ipopt", nlp, opts)
        elif plugin == "sqpmethod":  # one SQP iteration per decision (RTI-like), CasADi's own active-set QP
            opts = {"qpsol": "qrqp", "max_iter": 1, "print_header": False, "print_iteration": False, "print_time": False}
            opts |= {
                "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
                "error_on_fail": False,
            }
            opts |= {"hessian_approximation": "exact", "print_status": False}
            self.solver = ca.nlpsol("s", "sqpmethod", nlp, opts)
        elif plugin == "fatrop":
            opts = {"structure_detection": "auto", "print_time": False, "fatrop.print_level": 0, "debug": False}
            self.solver = ca.nlpsol("s", "fatrop", nlp, opts)
        else:
            raise ValueError(f"unknown CasADi plugin {plugin!r}")
        nx, nu = ocp.NXA, 7
        lbx = np.r_[np.tile(np.r_[[-np.inf] * 14, 0.0, [-np.inf] * 6], N + 1), np.tile(v["lbu"], N), np.zeros(N)]
        ubx = np.r_[np.full(nx * (N + 1), np.inf), np.tile(v["ubu"], N), np.full(N, np.inf)]
        self.bounds = dict(lbx=lbx, ubx=ubx, lbg=np.array(lbg), ubg=np.array(ubg))
        self.nz, self.nx, self.nu, self.N = z.shape[0], nx, nu, N
        self.z, self.lam_x, self.lam_g = None, None, None

    def solve(self, xa: np.ndarray, par: np.ndarray):
        N, nx, nu = self.N, self.nx, self.nu
        if self.z is None:
            self.z = np.r_[np.tile(xa, N + 1), np.tile(self.ctrl._hover, N), np.zeros(N)]
        args = dict(x0=self.z, p=np.r_[par.reshape(-1), xa], **self.bounds)
        if self.lam_x is not None:
            args |= dict(lam_x0=self.lam_x, lam_g0=self.lam_g)
        t0 = time.perf_counter()
        sol = self.solver(**args)
        dt = time.perf_counter() - t0
        st = self.solver.stats()
        self.z, self.lam_x, self.lam_g = (
            np.array(sol["x"]).ravel(),
            np.array(sol["lam_x"]).ravel(),
            np.array(sol["lam_g"]).ravel(),
        )
        X = self.z[: nx * (N + 1)].reshape(N + 1, nx)
        U = self.z[nx * (N + 1) : nx * (N + 1) + nu * N].reshape(N, nu)
        ok = (
            bool(st.get("success", True))
            or st.get("return_status") == "Maximum_Iterations_Exceeded"
            and self.plugin == "sqpmethod"
        )
        return dt, int(st.get("iter_count", 1)), ok, X, U


def run(name: str, seconds: float, extra: dict | None = None, controller: str | None = None):
    import gymnasium as gym

    import baselines
    import pf_gym  # noqa: F401

    ctrl_name, params = ROWS[name] if extra is None else (controller, dict(solver_options=extra))
    params = dict(params)
    plugin = params.pop("casadi", None)
    env = gym.make("pf_gym/PoseFollowing-v0", **ENV)
    ctrl = baselines.make(ctrl_name, env, verbose=True, **params)
    times, iters, fails = [], [], 0
    cpu = []  # process CPU time of each acados solve call: what preemption by other processes does not inflate
    if plugin is None:
        solve = ctrl.solver.solve

        def timed_solve():
            c0 = time.process_time()
            status = solve()
            cpu.append(time.process_time() - c0)
            return status

        ctrl.solver.solve = timed_solve
    if plugin is not None:
        cs = CasadiSolver(ctrl, plugin)

        def decide(x):  # the controller's decision with the CasADi NLP instead of acados
            nonlocal fails
            theta_bar = ctrl._theta_guess(x)
            xa = np.r_[x, ctrl._uprev]
            dt, it, ok, X, U = cs.solve(xa, ctrl._stage_parameters(theta_bar))
            times.append(dt)
            iters.append(it)
            fails += not ok
            ctrl._plan_x, ctrl._plan_u, ctrl._since = X, U, 0

        ctrl._decide = decide
    obs, _ = env.reset(seed=1000000)
    contour_max, t_end, term = 0.0, 0.0, False
    for i in range(int(round(seconds / env.unwrapped.plant.dt))):
        a, _ = ctrl.predict(obs)
        obs, _, term, trunc, info = env.step(a)
        contour_max, t_end = max(contour_max, info["contour_error"]), (i + 1) * env.unwrapped.plant.dt
        if term or trunc:
            break
    if plugin is None:
        st = ctrl.episode_stats()
        t = np.asarray(ctrl._times[1:]) * 1e3  # without the first decision's warm-up iterations
        iters, fails = ctrl._iters[1:], st["solver_failures"]
        c = np.asarray(cpu[ctrl.warmup_iterations if ctrl.nlp_solver == "SQP_RTI" else 1 :]) * 1e3
    else:
        t = np.asarray(times[1:]) * 1e3
        iters = iters[1:]
        c = np.full(1, np.nan)
    print(
        f"{name:16s} decisions {t.size + 1:5d}  median {np.median(t):8.3f} ms  p99 {np.percentile(t, 99):8.3f} ms  "
        f"max {t.max():8.3f} ms  cpu median {np.median(c):7.3f} p99 {np.percentile(c, 99):7.3f} ms  iterations {np.mean(iters):6.1f}  failures {fails}  theta {obs[13]:.4f}  "
        f"contour max {contour_max:.4f} m  {'ended' if term else 'running'} at {t_end:.2f} s",
        flush=True,
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="closed-loop seconds per row (default 3)")
    ap.add_argument(
        "--solvers", default="acados-rti,acados-rti-N40,acados-sqp,dq-rti,ipopt,sqp-qrqp", help=f"rows, of {sorted(ROWS)}"
    )
    ap.add_argument(
        "--sweep",
        default=None,
        help=f"instead of --solvers: run CONTROLLER (mpcc or dq-mpcc) with each acados option set of {sorted(SWEEP)}",
    )
    ap.add_argument("--only", default=None, help="with --sweep: a comma-separated subset of the option sets")
    args = ap.parse_args()
    if args.sweep is not None:
        if args.sweep not in ("mpcc", "dq-mpcc"):
            ap.error(f"--sweep must be mpcc or dq-mpcc, got {args.sweep!r}")
        rows = args.only.split(",") if args.only else list(SWEEP)
        bad = [n for n in rows if n not in SWEEP]
        if bad:
            ap.error(f"unknown option sets {bad}; expected some of {sorted(SWEEP)}")
        print(f"load average: {os.getloadavg()}, {os.cpu_count()} CPUs", flush=True)
        for n in rows:
            run(n, args.seconds, SWEEP[n], args.sweep)
        return
    names = args.solvers.split(",")
    bad = [n for n in names if n not in ROWS]
    if bad:
        ap.error(f"unknown solver rows {bad}; expected some of {sorted(ROWS)}")
    print(f"load average: {os.getloadavg()}, {os.cpu_count()} CPUs", flush=True)
    for n in names:
        run(n, args.seconds)


if __name__ == "__main__":
    main()
