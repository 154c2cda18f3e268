"""The time-optimal traversal of a reference under the plant's actuator limits: a physical bound to compare against.

A body that traverses the reference *exactly* -- ``p = p_d(θ(t))`` and
``q = q_d(θ(t))`` -- from rest, under the plant's limits, needs at least the
time this module computes with toppra (Pham & Pham, "A new approach to
time-optimal path parameterization based on reachability analysis", IEEE T-RO
2018). With ``x = θ̇²`` and ``u = θ̈`` along the path every wrench is affine in
``(u, x)``:

    p̈ = p_d′ u + p_d″ x                          ⇒  f = m (p_d′ u + p_d″ x − g)                (eq. 1a with gravity)
    ω_b = R_dᵀ ω_d θ̇,  ω̇_b = R_dᵀ(ω_d u + ω_d′ x)  ⇒  τ = J R_dᵀ(ω_d u + ω_d′ x) + (w × J w) x,  w = R_dᵀ ω_d   (eq. 1b)

(the cross term of ``d/dt R_dᵀ`` vanishes because ``ω_w ∥ ω_d``). Constraints used:

* the force box ``|f_i| ≤ force_limit`` and, if set, ``‖f‖ ≤ force_norm_limit``;
* with ``rotational=True`` (default) the torque box ``|τ_i| ≤ torque_limit``
  (body frame) and, if set, ``‖τ‖ ≤ torque_norm_limit``.

A norm limit is replaced by the circumscribed polyhedron ``n_k · w ≤ limit``
over the six axis directions and ``norm_faces`` unit directions of a
Fibonacci sphere (covering angle 3.2° for the default 2048, measured: the
polyhedron reaches at most ``limit / cos 3.2° ≈ 1.0016 limit`` in any
direction, exactly ``limit`` along the axes), which contains the ball: the feasible set only grows. Dropped: the action bound on ``θ̈`` (a
virtual input), the divergence limits, disturbances, the actuator delay. Every
dropped or relaxed constraint keeps the result a lower bound on the time of an
exact traversal; :attr:`TimeOptimalProfile.constraints` lists those used. (A
body that leaves the path -- cutting a corner within a tube, or ignoring the
attitude when only position is scored -- can be faster than this bound.)

Start at rest (``θ̇ = 0`` at ``theta_start``), free end velocity. toppra
enforces the constraints at the grid points (collocation) of ``n_grid``
intervals; the time is ``Σ 2Δθ / (θ̇_i + θ̇_{i+1})`` (constant ``θ̈`` per
interval). The grid error is ``O(1/n_grid)``: the default 2000 intervals
change the time by less than 0.1 % against 4000 on the built-in references
(``tests/model/test_time_optimal.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pf_gym._validate import finite_number, integer, positive_number
from pf_gym.algebra import quat

#: directions of the polyhedron that replaces a norm limit
DEFAULT_NORM_FACES = 2048
DEFAULT_GRID = 2000


def sphere_directions(n: int) -> np.ndarray:
    """``n`` nearly uniform unit vectors (Fibonacci sphere), shape ``(n, 3)``."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    r = np.sqrt(1.0 - z * z)
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


@dataclass(frozen=True)
class TimeOptimalProfile:
    """The time-optimal speed profile ``θ̇*(θ)`` on a grid, its time law and the constraints it obeys.

    Attributes: ``theta`` (grid, increasing), ``theta_dot`` (``θ̇*`` there),
    ``time`` (``t*(θ)``, 0 at the first node), ``path_speed`` (``‖p_d′(θ)‖`` on
    the grid, m per unit θ), ``constraints`` (names of the limits used).
    """

    theta: np.ndarray
    theta_dot: np.ndarray
    time: np.ndarray
    path_speed: np.ndarray
    constraints: tuple

    @property
    def total_time(self) -> float:
        """The time-optimal traversal time ``t*(θ_end)`` (s)."""
        return float(self.time[-1])

    def theta_dot_at(self, theta) -> np.ndarray:
        """``θ̇*(θ)`` (linear between grid nodes; clamped to the grid's ends)."""
        return np.interp(np.asarray(theta, dtype=np.float64), self.theta, self.theta_dot)

    def speed_at(self, theta) -> np.ndarray:
        """The body's speed ``θ̇*(θ) ‖p_d′(θ)‖`` (m/s) on the time-optimal traversal."""
        return np.interp(np.asarray(theta, dtype=np.float64), self.theta, self.theta_dot * self.path_speed)

    def time_at(self, theta) -> np.ndarray:
        """``t*(θ)`` (s) since the start."""
        return np.interp(np.asarray(theta, dtype=np.float64), self.theta, self.time)


def _polytope(box: float, norm: float | None, faces: int) -> tuple:
    """Rows ``F`` and bounds ``g`` of ``|w_i| ≤ box`` and the polyhedron around ``‖w‖ ≤ norm``."""
    rows = [np.eye(3), -np.eye(3)]
    bounds = [np.full(6, box)]
    if norm is not None:  # the axes (exact along them) and a Fibonacci sphere
        rows += [np.eye(3), -np.eye(3), sphere_directions(faces)]
        bounds.append(np.full(6 + faces, norm))
    return np.vstack(rows), np.concatenate(bounds)


def wrench_coefficients(plant, theta: np.ndarray, rotational: bool = True) -> tuple:
    """``(a, b, c)`` with ``w = a u + b x + c`` (rows over ``theta``), ``w = f`` or ``[f, τ]`` (module docstring)."""
    ref = plant.reference
    m = plant.mass
    d1, d2 = ref.d_position(theta), ref.dd_position(theta)
    a = [m * d1]
    b = [m * d2]
    c = [np.broadcast_to(-m * plant.gravity, d1.shape)]
    if rotational:
        qd = ref.attitude(theta)
        wd, dwd = quat.rotate(quat.conj(qd), ref.omega(theta)), quat.rotate(quat.conj(qd), ref.d_omega(theta))
        J = plant.inertia
        a.append(wd @ J.T)
        b.append(dwd @ J.T + np.cross(wd, wd @ J.T))
        c.append(np.zeros_like(d1))
    return np.concatenate(a, axis=1), np.concatenate(b, axis=1), np.concatenate(c, axis=1)


def time_optimal(
    plant,
    *,
    theta_start: float | None = None,
    theta_end: float | None = None,
    theta_tolerance: float = 1e-3,
    n_grid: int = DEFAULT_GRID,
    rotational: bool = True,
    norm_faces: int = DEFAULT_NORM_FACES,
) -> TimeOptimalProfile:
    """The time-optimal traversal of ``plant.reference`` from rest at ``theta_start`` to ``theta_end`` (module docstring).

    ``plant`` is a :class:`~pf_gym.model.plant.Plant` (its nominal mass,
    inertia, gravity and limits are used). ``theta_start`` defaults to ``θ0``,
    ``theta_end`` to ``θf − theta_tolerance``: where the env's episode ends
    (``theta_tolerance`` is the episode's rule; the default is the env's,
    :class:`pf_gym.envs.rules.EpisodeRules`; pass ``rules_of(env).theta_end(reference)``
    as ``theta_end`` for an env of other rules).
    Needs ``toppra`` (``pip install toppra``).
    """
    try:
        import toppra
        import toppra.algorithm
        import toppra.constraint
    except ImportError as e:  # pragma: no cover - a declared dependency
        raise ImportError("the time-optimal bound needs toppra: pip install toppra") from e
    ref = plant.reference
    t0 = ref.theta0 if theta_start is None else finite_number(theta_start, "theta_start")
    t1 = (
        ref.thetaf - positive_number(theta_tolerance, "theta_tolerance")
        if theta_end is None
        else finite_number(theta_end, "theta_end")
    )
    if not ref.theta0 <= t0 < t1 <= ref.thetaf:
        raise ValueError(f"need theta0 <= theta_start < theta_end <= thetaf = [{ref.theta0}, {ref.thetaf}], got {t0}, {t1}")
    n_grid = integer(n_grid, "n_grid", lo=10)
    norm_faces = integer(norm_faces, "norm_faces", lo=12)
    if not isinstance(rotational, (bool, np.bool_)):
        raise ValueError(f"rotational must be True or False, got {rotational!r}")
    grid = np.linspace(t0, t1, n_grid + 1)
    a, b, c = wrench_coefficients(plant, grid, bool(rotational))
    Ff, gf = _polytope(plant.force_limit, plant.force_norm_limit, norm_faces)
    names = ["force box ±%g N" % plant.force_limit]
    if plant.force_norm_limit is not None:
        names.append(f"force norm ≤ {plant.force_norm_limit:g} N (circumscribed polyhedron, {norm_faces} faces)")
    F, g = Ff, gf
    if rotational:
        Ft, gt = _polytope(plant.torque_limit, plant.torque_norm_limit, norm_faces)
        F = np.block([[Ff, np.zeros_like(Ff)], [np.zeros_like(Ft), Ft]])
        g = np.concatenate([gf, gt])
        names.append("torque box ±%g N·m (body frame, exact attitude traversal)" % plant.torque_limit)
        if plant.torque_norm_limit is not None:
            names.append(f"torque norm ≤ {plant.torque_norm_limit:g} N·m (circumscribed polyhedron, {norm_faces} faces)")
    if plant.has_gravity:
        names.append(f"gravity {plant.gravity.tolist()} m/s²")

    class _Wrench(toppra.constraint.LinearConstraint):
        def __init__(self):
            super().__init__()
            self.identical = True
            self.dof = 3

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            return a, b, c, F, g, None, None

    class _Path(toppra.interpolator.AbstractGeometricPath):
        def __call__(self, s, order=0):
            fn = (ref.position, ref.d_position, ref.dd_position)[order]
            return fn(np.clip(s, t0, t1))

        @property
        def dof(self):
            return 3

        @property
        def path_interval(self):
            return np.array([t0, t1])

    class _FreeEnd(toppra.algorithm.TOPPRA):
        def compute_controllable_sets(self, sdmin, sdmax):  # free end velocity: any θ̇ ≥ 0 at the last node
            return super().compute_controllable_sets(0.0, 1e8)

    algo = _FreeEnd([_Wrench()], _Path(), gridpoints=grid, solver_wrapper="seidel")
    _, sd, _ = algo.compute_parameterization(0.0, 0.0)
    if sd is None or not np.all(np.isfinite(sd)):
        raise ValueError(f"toppra found no feasible traversal of {ref.name!r} from rest under {names} (limits too tight?)")
    dtheta = np.diff(grid)
    vsum = sd[:-1] + sd[1:]
    if np.any(vsum <= 0):
        raise ValueError(
            f"the time-optimal profile of {ref.name!r} stalls (θ̇* = 0 on an interval): the limits cannot move the body"
        )
    time = np.concatenate([[0.0], np.cumsum(2.0 * dtheta / vsum)])
    return TimeOptimalProfile(
        theta=grid,
        theta_dot=sd,
        time=time,
        path_speed=np.linalg.norm(ref.d_position(grid), axis=-1),
        constraints=tuple(names),
    )


def time_optimal_bound(plant, **kwargs) -> float:
    """The time-optimal traversal time (s) of :func:`time_optimal` (same keywords)."""
    return time_optimal(plant, **kwargs).total_time
