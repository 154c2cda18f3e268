"""The validated keywords of ``PoseFollowing-v0``, the plant they describe, and the bounds they imply.

:class:`TaskConfig` checks the constructor keywords shared by the single env
and the vector env, stores each in canonical form (the reference as an object,
the inertia as a 3×3 matrix) and builds the typed :class:`~pf_gym.model.plant.Plant`
that controllers read, and the :class:`~pf_gym.envs.rules.EpisodeRules` of its
episodes. :func:`observation_bounds`, :func:`max_theta_dot` and
:func:`max_episode_steps` derive the finite observation box and the step count
from it; :meth:`TaskConfig.step_config` is the kernel's configuration record.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from pf_gym._validate import finite_number, float_array, integer, positive_number, shown
from pf_gym.envs import kernel as K
from pf_gym.envs.rules import DEFAULT_ARRIVAL_RADIUS, DEFAULT_REWARD_WEIGHTS, EpisodeRules  # noqa: F401 - re-exported
from pf_gym.model import disturbances as dist
from pf_gym.model.dynamics import (
    INERTIA_BOUNDS,
    MASS_BOUNDS,
    MAX_SUBSTEPS,
    THETA,
    THETA_DOT,
    P,
    Q,
    V,
    W,
    inertia_matrix,
    mass_value,
)
from pf_gym.model.plant import Plant
from pf_gym.model.references import Reference, make_reference
from pf_gym.model.references import table as T

REWARD_SCALES = {"progress": 0.075, "position": 1.0, "effort": 10.0}
#: the positive limits of the config (each a ``float``, checked by :func:`positive_number`)
POSITIVE_LIMITS = (
    "force_limit",
    "torque_limit",
    "theta_ddot_limit",
    "theta_tolerance",
    "max_position_error",
    "max_speed",
    "max_angular_speed",
)
#: the limits that are ``None`` (off) or a positive ``float``
OPTIONAL_LIMITS = ("force_norm_limit", "torque_norm_limit", "arrival_radius", "tube_radius")
#: the longest ``action_delay`` (control periods) accepted
MAX_ACTION_DELAY = 10_000
#: the most control periods an episode may have (``⌈max_time / dt⌉``). The clock is accumulated
#: (``t += dt``); after ``N`` periods its rounding error is at most ``u·N²·dt/2`` (``u = 2⁻⁵³``), which
#: reaches the half period of slack of ``t_truncate`` at ``N ≈ 10⁸`` -- up to there an episode is
#: truncated after exactly ``⌈max_time / dt⌉`` steps. (10⁸ periods are also ~10 minutes of one env's compute.)
MAX_EPISODE_STEPS = 10**8
#: the shortest control period ``dt`` (s): a 1 GHz control loop
MIN_DT = 1e-9
#: the longest episode ``max_time`` (s), about 30 years; keeps the observation bounds (which grow
#: with ``theta_ddot_limit · max_time²``) finite
MAX_TIME = 1e9
#: upper bound of every positive limit (forces N, torques N·m, θ̈ 1/s², speeds, distances m): far
#: beyond any rigid body, and small enough that the observation bounds derived from them stay finite
MAX_LIMIT = 1e12
#: the shortest ``timing_law`` ``T`` (s): ``θ̇ = 1/T`` stays ≤ 1e9
MIN_TIMING_LAW = 1e-9
#: the named paces a task may set (``pace``): the presets of ``baselines.profiles.PRESETS`` (checked by a test)
PACE_PRESETS = ("slow", "fast", "sinusoidal", "progressive", "medium", "conservative")
#: the keywords that are task settings, read by every controller alike (:meth:`TaskConfig.settings`)
SETTING_KEYS = (
    "pace",
    "timing_law",
    "force_limit",
    "torque_limit",
    "theta_ddot_limit",
    "force_norm_limit",
    "torque_norm_limit",
    "gravity",
    "action_delay",
    "tube_radius",
    "arrival_radius",
    "max_time",
)


@dataclass
class TaskConfig:
    """Validated parameters of ``PoseFollowing-v0`` (the env docstring documents each).

    The defaults of the episode's rules are :class:`~pf_gym.envs.rules.EpisodeRules`' own (one owner)."""

    reference: object = "spatial"
    mass: float = 1.0
    inertia: object = (0.01, 0.01, 0.01)
    dt: float = 1e-3
    substeps: int = 1
    disturbances: object = ()
    timing_law: float | None = None
    max_time: float = EpisodeRules.max_time
    reward_weights: dict | None = None
    force_limit: float = 100.0
    torque_limit: float = 10.0
    theta_ddot_limit: float = 10.0
    theta_tolerance: float = EpisodeRules.theta_tolerance
    max_position_error: float = EpisodeRules.max_position_error
    max_speed: float = EpisodeRules.max_speed
    max_angular_speed: float = EpisodeRules.max_angular_speed
    table_nodes: int | None = None
    gravity: object = None
    action_delay: int = 0
    force_norm_limit: float | None = None
    torque_norm_limit: float | None = None
    arrival_radius: float | None = EpisodeRules.arrival_radius
    tube_radius: float | None = EpisodeRules.tube_radius
    pace: object = EpisodeRules.pace
    plant: Plant = field(init=False, repr=False)
    rules: EpisodeRules = field(init=False, repr=False)

    def __post_init__(self):
        if isinstance(self.reference, str):
            self.reference = make_reference(self.reference)
        elif not isinstance(self.reference, Reference):
            raise ValueError(f"reference must be a reference name or a pf_gym.model.references.Reference, got {self.reference!r}")
        self.mass = mass_value(self.mass)
        self.inertia = inertia_matrix(self.inertia, "inertia")
        self.dt = positive_number(self.dt, "dt", lo=MIN_DT, why=" (s; a 1 GHz control loop at most)")
        self.substeps = integer(self.substeps, "substeps", lo=1, hi=MAX_SUBSTEPS)
        self.disturbances = dist.parse_all(self.disturbances)
        self._check_episode_body()
        if self.timing_law is not None:
            self.timing_law = positive_number(self.timing_law, "timing_law", lo=MIN_TIMING_LAW, why=" (s)")
        self.max_time = positive_number(self.max_time, "max_time", hi=MAX_TIME, why=" (s)")
        if self.max_time / self.dt > MAX_EPISODE_STEPS:
            raise ValueError(
                f"max_time / dt = {self.max_time:g} / {self.dt:g} = {self.max_time / self.dt:.3g} control periods; an episode "
                f"may have at most {MAX_EPISODE_STEPS:.0e} (pf_gym.envs.config.MAX_EPISODE_STEPS): lower max_time or raise dt"
            )
        self.reward_weights = _reward_weights(self.reward_weights)
        for name in POSITIVE_LIMITS:
            setattr(self, name, positive_number(getattr(self, name), name, hi=MAX_LIMIT))
        self.table_nodes = integer(self.table_nodes, "table_nodes", lo=8, hi=T.MAX_EXPLICIT_NODES, allow_none=True)
        self.gravity = gravity_vector(self.gravity)
        self.action_delay = integer(self.action_delay, "action_delay", lo=0, hi=MAX_ACTION_DELAY)
        for name in OPTIONAL_LIMITS:
            setattr(self, name, _optional_positive(getattr(self, name), name))
        self._check_hover()
        self.pace = pace_value(self.pace)
        self.rules = EpisodeRules(
            max_time=self.max_time,
            theta_tolerance=self.theta_tolerance,
            arrival_radius=self.arrival_radius,
            tube_radius=self.tube_radius,
            max_position_error=self.max_position_error,
            max_speed=self.max_speed,
            max_angular_speed=self.max_angular_speed,
            reward_weights=self.reward_weights,
            pace=self.pace,
        )
        self.plant = Plant(
            mass=self.mass,
            inertia=self.inertia,
            dt=self.dt,
            substeps=self.substeps,
            reference=self.reference,
            table=self.reference.table(self.table_nodes),
            action_high=[self.force_limit] * 3 + [self.torque_limit] * 3 + [self.theta_ddot_limit],
            timing_law=self.timing_law,
            gravity=np.zeros(3) if self.gravity is None else self.gravity,
            action_delay=self.action_delay,
            force_norm_limit=self.force_norm_limit,
            torque_norm_limit=self.torque_norm_limit,
            _rules=self.rules,
        )

    def _check_episode_body(self) -> None:
        """The episode's mass and inertia (after ``mass_randomization``, ``model_mismatch``) must stay within the plant's bounds."""
        (m_lo, m_hi), (j_lo, j_hi) = dist.scale_bounds(self.disturbances)
        ev = np.linalg.eigvalsh(self.inertia)
        for what, lo, hi, bounds, unit in (
            ("mass", self.mass * m_lo, self.mass * m_hi, MASS_BOUNDS, "kg"),
            ("inertia", ev[0] * j_lo, ev[-1] * j_hi, INERTIA_BOUNDS, "kg m^2"),
        ):
            if not (bounds[0] <= lo and hi <= bounds[1]):
                raise ValueError(
                    f"disturbances: the episode's {what} (nominal times the product of the mass_randomization and "
                    f"model_mismatch ranges) reaches [{lo:.3g}, {hi:.3g}] {unit}; it must stay within [{bounds[0]:g}, {bounds[1]:g}] "
                    "(pf_gym.model.dynamics): narrow the ranges"
                )

    def _check_hover(self) -> None:
        """With gravity, the force limits must admit the hover force ``−m g`` (else the body cannot stay on a path)."""
        if self.gravity is None:
            return
        hover = self.mass * np.abs(self.gravity)
        if np.max(hover) > self.force_limit:
            raise ValueError(
                f"force_limit = {self.force_limit:g} N cannot hold the hover force m·|g_i| = {np.max(hover):g} N "
                f"(mass {self.mass:g} kg, gravity {self.gravity.tolist()} m/s^2)"
            )
        if self.force_norm_limit is not None and float(np.linalg.norm(hover)) > self.force_norm_limit:
            raise ValueError(
                f"force_norm_limit = {self.force_norm_limit:g} N cannot hold the hover force m·‖g‖ = "
                f"{np.linalg.norm(hover):g} N (mass {self.mass:g} kg, gravity {self.gravity.tolist()} m/s^2)"
            )

    @classmethod
    def parameters(cls) -> list:
        """The constructor keywords as keyword-only ``inspect.Parameter`` objects with their defaults: the one
        declaration of the envs' plant keywords (the single env spells them out, checked against this; the vector
        env's signature is made of them)."""
        import inspect

        return [
            inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, default=f.default)
            for f in dataclasses.fields(cls)
            if f.init
        ]

    @classmethod
    def keywords(cls) -> tuple:
        """The constructor keywords, in order (the env's keywords besides ``render_mode``)."""
        return tuple(f.name for f in dataclasses.fields(cls) if f.init)

    def settings(self) -> dict:
        """The task settings every controller may read alike (:data:`SETTING_KEYS`): the pace, the timing law,
        the limits, gravity, the delay, the radii and the time limit, as plain Python values.

        ``pace`` is the task's progress pace ``θ_vd`` (a preset name or a positive number, ``None``: not set);
        the built-in laws run at it when they are given no ``profile``
        (:func:`baselines.profiles.task_pace`), and a user's controller reads the same value here
        (``env.unwrapped.config.settings()["pace"]``). It changes nothing in the plant or the episode.
        """
        out = {}
        for key in SETTING_KEYS:
            v = getattr(self, key)
            out[key] = v.tolist() if isinstance(v, np.ndarray) else v
        return out

    @property
    def table(self):
        """The reference's interpolation table that the kernels evaluate (``plant.table``)."""
        return self.plant.table

    def step_config(self) -> np.ndarray:
        """The kernel's configuration record (:data:`pf_gym.envs.kernel.STEP_CONFIG`).

        ``t_truncate``: an episode is truncated once ``t ≥ t_truncate``, i.e. after
        :func:`max_episode_steps` periods (half a period of slack absorbs the
        rounding of the accumulated ``t``).
        """
        w = self.reward_weights
        low, high = observation_bounds(self)
        tab = self.plant.table
        return K.step_config(
            dt=self.dt,
            substeps=self.substeps,
            theta_tolerance=self.theta_tolerance,
            max_position_error=self.max_position_error,
            max_speed=self.max_speed,
            max_angular_speed=self.max_angular_speed,
            w_progress=w["progress"],
            w_position=w["position"],
            w_attitude=w["attitude"],
            w_effort=w["effort"],
            progress_scale=REWARD_SCALES["progress"],
            position_scale=REWARD_SCALES["position"],
            effort_scale=REWARD_SCALES["effort"],
            action_low=self.plant.action_low,
            action_high=self.plant.action_high,
            obs_low=low,
            obs_high=high,
            theta0=tab.theta0,
            h=tab.h,
            thetaf=tab.thetaf,
            t_truncate=(max_episode_steps(self) - 0.5) * self.dt,
            has_gravity=self.plant.has_gravity,
            gravity=self.plant.gravity,
            force_norm_limit=_or_inf(self.force_norm_limit),
            torque_norm_limit=_or_inf(self.torque_norm_limit),
            arrival_radius=_or_inf(self.arrival_radius),
            follow_closest=self.tube_radius is not None or self.arrival_radius is not None,
            closed=bool(self.reference.closed),
            contact_radius=_or_inf(self.arrival_radius),
            tube_radius=_or_inf(self.tube_radius),
            tube_half_window=K.TUBE_STEP_WINDOW * (tab.thetaf - tab.theta0),
            tube_coarse=K.TUBE_STEP_COARSE,
        )


def _optional_positive(value, name: str) -> float | None:
    if value is None or (value is False and name == "arrival_radius"):  # False: off (TOML has no null)
        return None
    try:
        return positive_number(value, name, hi=MAX_LIMIT)
    except ValueError:
        raise ValueError(f"{name} must be None or a positive finite number <= {MAX_LIMIT:g}, got {shown(value)}") from None


def pace_value(value):
    """``pace`` in canonical form: ``None``, a preset name of :data:`PACE_PRESETS` or a positive finite ``float`` (1/s)."""
    if value is None:
        return None
    if isinstance(value, str):
        if value not in PACE_PRESETS:
            raise ValueError(f"pace must be None, a positive number or one of {list(PACE_PRESETS)}, got {value!r}")
        return value
    try:
        return positive_number(value, "pace", hi=MAX_LIMIT, why=" (θ_vd, 1/s)")
    except ValueError:
        raise ValueError(
            f"pace must be None, a positive number (θ_vd, 1/s) or one of {list(PACE_PRESETS)}, got {shown(value)}"
        ) from None


def _or_inf(value) -> float:
    return math.inf if value is None else float(value)


def gravity_vector(value) -> np.ndarray | None:
    """``gravity`` in canonical form: ``None``, or a world 3-vector (m/s²) from a scalar ``g ≥ 0`` (along −z) or 3 numbers."""
    if value is None:
        return None
    a = float_array(value)
    if a is not None and a.shape == () and np.isfinite(a) and a >= 0:
        return np.array([0.0, 0.0, -float(a)])
    if a is not None and a.shape == (3,) and np.all(np.isfinite(a)):
        return a.copy()
    raise ValueError(
        "gravity must be None, a non-negative number g (m/s^2, pointing along -z) or a world 3-vector of finite numbers, "
        f"got {value!r}"
    )


def _reward_weights(value) -> dict:
    w = dict(DEFAULT_REWARD_WEIGHTS)
    if value is None:
        return w
    if not isinstance(value, dict):
        raise ValueError(f"reward_weights must be a dict with keys {sorted(w)}, got {value!r}")
    unknown = sorted(set(value) - set(w), key=str)
    if unknown:
        raise ValueError(f"unknown reward_weights key(s) {unknown}; expected some of {sorted(w)}")
    for k, v in value.items():
        try:
            x = finite_number(v, f"reward_weights[{k!r}]")
        except ValueError:
            x = math.nan
        if not 0 <= x <= MAX_LIMIT:  # above, the sum of the weighted terms can overflow to ±inf
            raise ValueError(f"reward_weights[{k!r}] must be a non-negative number <= {MAX_LIMIT:g}, got {v!r}")
        w[k] = x
    return w


def action_high_f32(cfg: TaskConfig) -> np.ndarray:
    """The action bounds as float32, rounded towards zero so that the action space lies inside the clip bounds."""
    high = cfg.plant.action_high
    h = high.astype(np.float32)
    return np.where(h.astype(np.float64) > high, np.nextafter(h, np.float32(0)), h).astype(np.float32)


def max_theta_dot(cfg: TaskConfig) -> float:
    """Bound on ``|θ̇|`` over an episode.

    With a timing law ``θ̇ = 1/T``. Otherwise ``|θ̇(0)| ≤ θ̈_max·max_time`` (checked
    at reset) and ``|θ̈| ≤ θ̈_max``, so ``|θ̇| ≤ 2·θ̈_max·max_time`` until truncation.
    """
    if cfg.timing_law is not None:
        return 1.0 / cfg.timing_law
    return 2.0 * cfg.theta_ddot_limit * cfg.max_time


def observation_bounds(cfg: TaskConfig) -> tuple[np.ndarray, np.ndarray]:
    """Finite ``(low, high)`` of the observation, implied by the divergence limits.

    A state that has not diverged has ``‖p − p_d‖ ≤ max_position_error``,
    ``‖ṗ‖ ≤ max_speed``, ``‖ω‖ ≤ max_angular_speed`` and ``|θ̇| ≤``
    :func:`max_theta_dot`; with the sampled maxima of ``‖p_d‖``, ``‖p_d′‖``,
    ``‖ω_d‖`` (10 % margin) this bounds every entry, including ``q̂_e`` (eq. 6)
    and ``ω̂_e`` (eq. 15b). Observations are clipped to these bounds, which only
    acts on the step where the state diverges (and on far tails of observation noise).
    """
    ref = cfg.reference
    th = np.linspace(ref.theta0, ref.thetaf, 2049)
    pd = 1.1 * float(np.max(np.linalg.norm(ref.position(th), axis=-1))) + 1.0
    dpd = 1.1 * float(np.max(np.linalg.norm(ref.d_position(th), axis=-1))) + 1.0
    wd = 1.1 * float(np.max(np.linalg.norm(ref.omega(th), axis=-1))) + 1.0
    pmax = cfg.max_position_error + pd  # ‖p‖
    pe = pmax + pd  # ‖p_e‖ = ‖p − R(q_e) p_d‖
    vmax, wmax, thd = cfg.max_speed, cfg.max_angular_speed, max_theta_dot(cfg)
    th_pad = thd * cfg.max_time
    high = np.empty(K.OBS_DIM)
    high[P], high[V], high[Q], high[W] = pmax, vmax, 1.0, wmax
    high[THETA_DOT] = thd
    high[K.OBS_QE : K.OBS_QE_D] = 1.0  # rotation part of q̂_e
    high[K.OBS_QE_D : K.OBS_WE] = 0.5 * pe  # dual part ½ [0, p_e] ∘ q_e
    high[K.OBS_WE : K.OBS_WE + 4] = wmax + thd * wd  # ω_w − θ̇ R_e ω_d
    high[K.OBS_WE + 4 : K.OBS_DIM] = vmax + pmax * wmax + thd * (dpd + pd * wd + pe * wd)  # ṗ + p × ω_w − θ̇ (…)
    low = -high
    low[THETA], high[THETA] = ref.theta0 - th_pad, ref.thetaf + th_pad
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):  # e.g. a user reference reaching 1e300 m
        raise ValueError(
            f"the observation bounds overflow: reference {ref.name!r} reaches ‖p_d‖ = {pd:.3g} m, ‖p_d′‖ = {dpd:.3g} m, "
            f"‖ω_d‖ = {wd:.3g} rad with max_position_error = {cfg.max_position_error:g}, max_speed = {cfg.max_speed:g}, "
            f"max_angular_speed = {cfg.max_angular_speed:g}, |θ̇| ≤ {thd:g}; scale the reference or the limits down"
        )
    return low, high


def max_episode_steps(cfg: TaskConfig) -> int:
    """``⌈max_time / dt⌉``: the step count at which an episode is truncated (``t ≥ max_time``)."""
    return max(1, int(math.ceil(cfg.max_time / cfg.dt - 1e-9)))


def env_spec(spec, cfg: TaskConfig, keywords: dict):
    """``spec`` with ``max_episode_steps`` = :func:`max_episode_steps` (the env's own horizon) when it has none.

    ``gym.make`` sets a spec without a step count (no ``TimeLimit`` is registered);
    an env made directly (``spec`` None) gets one of its own, id
    ``pf_gym/PoseFollowing-v0`` with its ``keywords``, so ``gym.make(env.spec)``
    makes it again. Wrappers that read the count (``TimeAwareObservation``) then work.
    """
    from gymnasium.envs.registration import EnvSpec

    steps = max_episode_steps(cfg)
    if spec is None:
        return EnvSpec(
            id="pf_gym/PoseFollowing-v0",
            entry_point="pf_gym.envs.pose_following:PoseFollowingEnv",
            vector_entry_point="pf_gym.envs.vector:PoseFollowingVectorEnv",
            max_episode_steps=steps,
            kwargs=dict(keywords),
        )
    return spec if spec.max_episode_steps is not None else dataclasses.replace(spec, max_episode_steps=steps)


class PlantShortcuts:
    """``plant``, ``rules`` and the shortcuts ``reference``, ``mass``, ``inertia``, ``dt``, ``timing_law`` of an env
    with a ``config``."""

    config: TaskConfig

    @property
    def plant(self) -> Plant:
        """The nominal model (:class:`~pf_gym.model.plant.Plant`) that controllers read."""
        return self.config.plant

    @property
    def rules(self) -> EpisodeRules:
        """What an episode asks (:class:`~pf_gym.envs.rules.EpisodeRules`): time limit, tolerances, radii, reward weights."""
        return self.config.rules

    @property
    def reference(self):
        """The reference Γ (``plant.reference``)."""
        return self.config.plant.reference

    @property
    def mass(self) -> float:
        """Nominal mass, kg (``plant.mass``)."""
        return self.config.plant.mass

    @property
    def inertia(self) -> np.ndarray:
        """Nominal 3×3 inertia, kg·m² (``plant.inertia``, read-only)."""
        return self.config.plant.inertia

    @property
    def dt(self) -> float:
        """Control period, s (``plant.dt``)."""
        return self.config.plant.dt

    @property
    def timing_law(self) -> float | None:
        """``T`` of the clock-driven timing law, or ``None`` (``plant.timing_law``)."""
        return self.config.plant.timing_law
