"""Configuration and batched state of the pose-following task.

:class:`TaskConfig` validates the constructor keywords shared by the single env
and the vector env; :class:`Batch` holds the arrays of ``N`` bodies and calls
the compiled kernel (:mod:`pf_gym.envs.kernel`). A single env is a batch of one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import disturbances as dist
from .. import quat
from .._validate import finite_number
from .._validate import positive_number as _positive
from ..dynamics import NU, NX, inertia_matrix, make_state
from ..references import Reference, make_reference
from ..references import table as T
from . import kernel as K

DEFAULT_REWARD_WEIGHTS = {"progress": 1.0, "position": 1.0, "attitude": 0.5, "effort": 0.01}
REWARD_SCALES = {"progress": 0.075, "position": 1.0, "effort": 10.0}


@dataclass
class TaskConfig:
    """Validated parameters of ``PoseFollowing-v0`` (see the env docstring for each)."""

    reference: object = "spatial"
    mass: float = 1.0
    inertia: object = (0.01, 0.01, 0.01)
    dt: float = 1e-3
    substeps: int = 1
    disturbances: object = ()
    timing_law: float | None = None
    max_time: float = 120.0
    reward_weights: dict | None = None
    force_limit: float = 100.0
    torque_limit: float = 10.0
    theta_ddot_limit: float = 10.0
    theta_tolerance: float = 1e-3
    max_position_error: float = 1e3
    max_speed: float = 1e3
    max_angular_speed: float = 1e4
    table_nodes: int | None = None
    ref: Reference = field(init=False, repr=False)
    J: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        if isinstance(self.reference, str):
            self.ref = make_reference(self.reference)
        elif isinstance(self.reference, Reference):
            self.ref = self.reference
        else:
            raise ValueError(f"reference must be a reference name or a pf_gym.references.Reference, got {self.reference!r}")
        self.mass = _positive(self.mass, "mass")
        self.J = inertia_matrix(self.inertia, "inertia")
        self.dt = _positive(self.dt, "dt")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, (int, np.integer)) or self.substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps!r}")
        self.substeps = int(self.substeps)
        self.disturbances = dist.parse_all(self.disturbances)
        if self.timing_law is not None:
            self.timing_law = _positive(self.timing_law, "timing_law")
        self.max_time = _positive(self.max_time, "max_time")
        w = dict(DEFAULT_REWARD_WEIGHTS)
        if self.reward_weights is not None:
            if not isinstance(self.reward_weights, dict):
                raise ValueError(f"reward_weights must be a dict with keys {sorted(w)}, got {self.reward_weights!r}")
            unknown = sorted(set(self.reward_weights) - set(w))
            if unknown:
                raise ValueError(f"unknown reward_weights key(s) {unknown}; expected some of {sorted(w)}")
            for k, value in self.reward_weights.items():
                try:
                    v = float(value) if not isinstance(value, (bool, str, bytes)) else math.nan
                except (TypeError, ValueError):
                    v = math.nan
                if not math.isfinite(v) or v < 0:
                    raise ValueError(f"reward_weights[{k!r}] must be a non-negative number, got {value!r}")
                w[k] = v
        self.reward_weights = w
        for name in (
            "force_limit",
            "torque_limit",
            "theta_ddot_limit",
            "theta_tolerance",
            "max_position_error",
            "max_speed",
            "max_angular_speed",
        ):
            setattr(self, name, _positive(getattr(self, name), name))
        if self.table_nodes is not None and (
            isinstance(self.table_nodes, bool) or not isinstance(self.table_nodes, (int, np.integer)) or self.table_nodes < 8
        ):
            raise ValueError(f"table_nodes must be None or an integer >= 8, got {self.table_nodes!r}")
        self.table = self.ref.table(None if self.table_nodes is None else int(self.table_nodes))

    @property
    def action_high(self) -> np.ndarray:
        return np.array([self.force_limit] * 3 + [self.torque_limit] * 3 + [self.theta_ddot_limit])

    def cfg_vector(self) -> np.ndarray:
        """The kernel's ``cfg`` (layout ``kernel.CFG_FIELDS``, then the observation bounds)."""
        w = self.reward_weights
        low, high = observation_bounds(self)
        head = np.array(
            [
                self.dt,
                self.substeps,
                self.theta_tolerance,
                self.max_position_error,
                self.max_speed,
                self.max_angular_speed,
                w["progress"],
                w["position"],
                w["attitude"],
                w["effort"],
                REWARD_SCALES["progress"],
                REWARD_SCALES["position"],
                REWARD_SCALES["effort"],
            ]
        )
        return np.concatenate([head, low, high])


RESET_OPTIONS = ("p", "v", "q", "w", "theta", "theta_dot", "random_start")
RANDOM_START_KEYS = ("radius", "max_angle", "theta")


def _option_vec(options, key, n, default):
    if key not in options or options[key] is None:
        return default
    try:
        a = np.asarray(options[key], dtype=np.float64)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != np.shape(default) or not np.all(np.isfinite(a)):
        raise ValueError(f"reset option {key!r} must be {n} finite number(s), got {options[key]!r}")
    return a


def _spec_number(spec, key, default):
    return finite_number(spec.get(key, default), f"random_start[{key!r}]")


def max_theta_dot(cfg: TaskConfig) -> float:
    """Bound on ``|θ̇|`` over an episode.

    With a timing law ``θ̇ = 1/T``. Otherwise ``|θ̇(0)| ≤ θ̈_max·max_time`` (checked
    at reset) and ``|θ̈| ≤ θ̈_max``, so ``|θ̇| ≤ 2·θ̈_max·max_time`` until truncation.
    """
    if cfg.timing_law is not None:
        return 1.0 / cfg.timing_law
    return 2.0 * cfg.theta_ddot_limit * cfg.max_time


def _reference_pose(cfg: TaskConfig, theta: float):
    """``(p_d, q_d)`` at ``theta`` from the env's table: the reference exactly as the
    kernels see it (a start "on the reference" has zero observed error), and ~100×
    cheaper than the exact rotation-minimizing frame."""
    r = cfg.table.evaluate(float(theta))
    return r[T.P : T.P + 3].copy(), r[T.Q : T.Q + 4].copy()


def initial_state(cfg: TaskConfig, rng: np.random.Generator, options: dict | None) -> np.ndarray:
    """The start state for ``reset(options=...)`` (documented in the env docstring).

    Random parts are drawn first (always in the same order, whatever the
    explicit options), then explicit options override them; with
    ``random_start`` and no explicit ``theta``, θ is the closest-point parameter
    of the final start position near the anchor.
    """
    if options is None:
        options = {}
    elif not isinstance(options, dict):
        raise ValueError(f"reset options must be a dict with keys among {list(RESET_OPTIONS)}, got {options!r}")
    unknown = sorted(set(options) - set(RESET_OPTIONS), key=str)
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; expected some of {list(RESET_OPTIONS)}")
    ref = cfg.ref
    span = ref.thetaf - ref.theta0
    theta_opt = options.get("theta") is not None
    theta = float(_option_vec(options, "theta", 1, np.float64(ref.theta0)))
    if not ref.theta0 <= theta <= ref.thetaf:
        raise ValueError(f"reset option 'theta' must lie in [{ref.theta0}, {ref.thetaf}], got {theta}")
    rs = options.get("random_start", False)
    if rs is not True and rs is not False and rs is not None and not isinstance(rs, dict):
        raise ValueError(
            f"reset option 'random_start' must be True/False or a dict with keys {list(RANDOM_START_KEYS)}, got {rs!r}"
        )
    anchor = None
    if rs:
        spec = {} if rs is True else rs
        bad = sorted(set(spec) - set(RANDOM_START_KEYS), key=str)
        if bad:
            raise ValueError(f"unknown random_start key(s) {bad}; expected some of {list(RANDOM_START_KEYS)}")
        radius = _spec_number(spec, "radius", 3.0)
        max_angle = _spec_number(spec, "max_angle", math.pi)
        if radius < 0:
            raise ValueError(f"random_start['radius'] must be a non-negative number, got {spec.get('radius')!r}")
        if not 0 <= max_angle <= math.pi:
            raise ValueError(f"random_start['max_angle'] must lie in [0, pi], got {spec.get('max_angle')!r}")
        win = spec.get("theta", (ref.theta0, ref.theta0 + 0.1 * span))
        try:
            lo, hi = (float(v) for v in win)
        except (TypeError, ValueError):
            raise ValueError(f"random_start['theta'] must be an interval (lo, hi), got {win!r}") from None
        if not (ref.theta0 <= lo <= hi <= ref.thetaf):
            raise ValueError(f"random_start['theta'] must be an interval inside [{ref.theta0}, {ref.thetaf}], got {win!r}")
        anchor = rng.uniform(lo, hi)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        p = _reference_pose(cfg, anchor)[0] + radius * rng.uniform() ** (1.0 / 3.0) * d
        if max_angle >= math.pi:
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
        else:
            axis = rng.normal(size=3)
            q = quat.mul(quat.from_axis_angle(axis, rng.uniform(0.0, max_angle)), _reference_pose(cfg, anchor)[1])
    else:
        p, q = _reference_pose(cfg, theta)
    p = _option_vec(options, "p", 3, p)
    v = _option_vec(options, "v", 3, np.zeros(3))
    q = _option_vec(options, "q", 4, np.asarray(q, dtype=np.float64))
    q = quat.check_unit(q, "reset option 'q'") / np.linalg.norm(q)
    w = _option_vec(options, "w", 3, np.zeros(3))
    if anchor is not None and not theta_opt:
        th, _ = ref.project(p, theta_guess=anchor, window=0.25 * span)
        theta = float(th)
    theta_dot = float(_option_vec(options, "theta_dot", 1, np.float64(0.0)))
    if cfg.timing_law is not None:
        theta_dot = 1.0 / cfg.timing_law
    elif abs(theta_dot) > 0.5 * max_theta_dot(cfg):
        raise ValueError(
            f"reset option 'theta_dot' must satisfy |theta_dot| <= theta_ddot_limit * max_time = {0.5 * max_theta_dot(cfg):g}, got {theta_dot!r}"
        )
    # the start must not already violate the divergence limits (Episode End)
    dist = float(np.linalg.norm(p - _reference_pose(cfg, theta)[0]))
    for name, value, limit in (
        ("p", dist, cfg.max_position_error),
        ("v", float(np.linalg.norm(v)), cfg.max_speed),
        ("w", float(np.linalg.norm(w)), cfg.max_angular_speed),
    ):
        if value > limit:
            what = "distance to p_d(theta)" if name == "p" else "norm"
            raise ValueError(f"reset option {name!r}: {what} {value:g} exceeds the divergence limit {limit:g}")
    return make_state(p, v, q, w, theta, theta_dot)


def observation_bounds(cfg: TaskConfig) -> tuple[np.ndarray, np.ndarray]:
    """Finite ``(low, high)`` of the observation, implied by the divergence limits.

    A state that has not diverged has ``‖p − p_d‖ ≤ max_position_error``,
    ``‖ṗ‖ ≤ max_speed``, ``‖ω‖ ≤ max_angular_speed`` and ``|θ̇| ≤``
    :func:`max_theta_dot`; with the sampled maxima of ``‖p_d‖``, ``‖p_d′‖``,
    ``‖ω_d‖`` (10 % margin) this bounds every entry, including ``q̂_e`` (eq. 6)
    and ``ω̂_e`` (eq. 15b). Observations are clipped to these bounds, which only
    acts on the step where the state diverges (and on far tails of observation noise).
    """
    ref = cfg.ref
    th = np.linspace(ref.theta0, ref.thetaf, 2049)
    pd = 1.1 * float(np.max(np.linalg.norm(ref.position(th), axis=-1))) + 1.0
    dpd = 1.1 * float(np.max(np.linalg.norm(ref.d_position(th), axis=-1))) + 1.0
    wd = 1.1 * float(np.max(np.linalg.norm(ref.omega(th), axis=-1))) + 1.0
    pmax = cfg.max_position_error + pd  # ‖p‖
    pe = pmax + pd  # ‖p_e‖ = ‖p − R(q_e) p_d‖
    vmax, wmax, thd = cfg.max_speed, cfg.max_angular_speed, max_theta_dot(cfg)
    th_pad = thd * cfg.max_time
    high = np.empty(K.OBS_DIM)
    low = np.empty(K.OBS_DIM)
    high[0:3], high[3:6], high[6:10], high[10:13] = pmax, vmax, 1.0, wmax
    low[:13] = -high[:13]
    low[13], high[13] = ref.theta0 - th_pad, ref.thetaf + th_pad
    low[14], high[14] = -thd, thd
    high[15:19] = 1.0  # rotation part of q̂_e
    high[19:23] = 0.5 * pe  # dual part ½ [0, p_e] ∘ q_e
    high[23:27] = wmax + thd * wd  # ω_w − θ̇ R_e ω_d
    high[27:31] = vmax + pmax * wmax + thd * (dpd + pd * wd + pe * wd)  # ṗ + p × ω_w − θ̇ (R_e b_d + p_e × R_e ω_d)
    low[15:] = -high[15:]
    return low, high


def max_episode_steps(cfg: TaskConfig) -> int:
    """``⌈max_time / dt⌉``: the step count at which an episode is truncated (``t ≥ max_time``)."""
    return max(1, int(math.ceil(cfg.max_time / cfg.dt - 1e-9)))


class Batch:
    """Arrays of ``n`` bodies and the compiled step (shared by the single and vector envs)."""

    def __init__(self, cfg: TaskConfig, n: int):
        self.cfg = cfg
        self.n = n
        self.x = np.zeros((n, NX))
        self.t = np.zeros(n)
        self.u = np.zeros((n, NU))
        self.mass = np.full(n, cfg.mass)
        self.J = np.repeat(cfg.J[None], n, axis=0)
        self.Jinv = np.repeat(np.linalg.inv(cfg.J)[None], n, axis=0)
        self.timing = np.zeros((n, 2))
        npulse = sum(isinstance(s, (dist.WrenchPulse, dist.Wind, dist.RandomPulse)) for s in cfg.disturbances)
        self.pulses = np.zeros((n, npulse, K.PULSE_WIDTH))
        self.noise = np.zeros((n, 6))
        self.obs_noise = np.zeros((n, 12))
        self.wrench_std = np.zeros((n, 6))
        self.obs_std = np.zeros((n, 12))
        self.obs = np.zeros((n, K.OBS_DIM))
        self.aux = np.zeros((n, K.NAUX))
        self.reward = np.zeros(n)
        self.ulo = -cfg.action_high
        self.uhi = cfg.action_high.copy()
        self.cfgv = cfg.cfg_vector()
        self.obs_lo, self.obs_hi = observation_bounds(cfg)
        #: an episode is truncated once ``t >= t_truncate``: after ``max_episode_steps(cfg)``
        #: steps (half a step of slack absorbs the rounding of the accumulated ``t``)
        self.t_truncate = (max_episode_steps(cfg) - 0.5) * cfg.dt
        self.any_wrench_noise = False
        self.any_obs_noise = False

    def reset_rows(self, rows, rngs, options_list):
        """Reset bodies ``rows``, each with its generator and options; refresh their observations."""
        cfg = self.cfg
        for i, rng, opts in zip(rows, rngs, options_list):
            comp = dist.compile_episode(cfg.disturbances, rng)
            self.x[i] = initial_state(cfg, rng, opts)
            self.t[i] = 0.0
            self.mass[i] = cfg.mass * comp.mass_scale
            self.J[i] = cfg.J * comp.inertia_scale
            self.Jinv[i] = np.linalg.inv(self.J[i])
            self.timing[i] = (cfg.timing_law or 0.0, self.x[i, 13])
            self.pulses[i] = comp.pulses
            self.wrench_std[i] = comp.wrench_std
            self.obs_std[i] = comp.obs_std
            self.noise[i] = 0.0
            self.obs_noise[i] = rng.normal(0.0, comp.obs_std) if comp.has_obs_noise else 0.0
        self.any_wrench_noise = bool(np.any(self.wrench_std > 0))
        self.any_obs_noise = bool(np.any(self.obs_std > 0))
        rows = np.asarray(rows, dtype=np.int64)
        sub = slice(None) if len(rows) == self.n else rows
        x, t, obs, aux, on = self.x[sub], self.t[sub], self.obs[sub], self.aux[sub], self.obs_noise[sub]
        tab = cfg.table
        K.reset_batch(x, t, tab.data, tab.theta0, tab.h, obs, aux, on)
        np.clip(obs, self.obs_lo, self.obs_hi, out=obs)
        if not isinstance(sub, slice):
            self.x[sub], self.t[sub], self.obs[sub], self.aux[sub] = x, t, obs, aux

    def draw_noise(self, rngs):
        if self.any_wrench_noise:
            for i, rng in enumerate(rngs):
                self.noise[i] = rng.normal(0.0, self.wrench_std[i])
        if self.any_obs_noise:
            for i, rng in enumerate(rngs):
                self.obs_noise[i] = rng.normal(0.0, self.obs_std[i])

    def step(self, actions) -> None:
        tab = self.cfg.table
        bad = K.step_batch(
            self.x,
            self.t,
            actions,
            self.ulo,
            self.uhi,
            self.mass,
            self.J,
            self.Jinv,
            self.timing,
            self.pulses,
            self.noise,
            self.obs_noise,
            tab.data,
            tab.theta0,
            tab.h,
            tab.thetaf,
            self.cfgv,
            self.obs,
            self.aux,
            self.reward,
        )
        if bad >= 0:
            raise ValueError(f"action must be finite; got {np.asarray(actions)[bad].tolist()} (entry {bad} of the batch)")


def action_high_f32(cfg: TaskConfig) -> np.ndarray:
    """``cfg.action_high`` as float32, rounded towards zero so that the action space lies inside the clip bounds."""
    high = cfg.action_high
    h = high.astype(np.float32)
    return np.where(h.astype(np.float64) > high, np.nextafter(h, np.float32(0)), h).astype(np.float32)
