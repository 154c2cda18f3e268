"""Trained Stable-Baselines3 policies as pf_gym controllers, and :func:`load_controller`."""

from __future__ import annotations

import os

import numpy as np

from pf_gym._validate import boolean, float_array, integer, positive_number, shown
from pf_gym.envs import plant_of as plant_of_env
from pf_gym.envs.kernel import OBS_DIM
from pf_gym.model.dynamics import NU
from pf_gym.rl.models import file_sha256, load_model, require_sb3, shipped_model_path
from pf_gym.rl.residual_maps import O_BASE, Tables, make_base
from pf_gym.rl.residual_maps import OBS_DIM as RESIDUAL_OBS_DIM
from pf_gym.rl.theta_features import FEATURE_DIM, ThetaFeatures
from pf_gym.rl.theta_loop import InnerLoop, action_high, check_v_range, decision_steps, theta_command
from pf_gym.rl.theta_preview import PREVIEW_DIM

#: the keys of a θ-policy's ``policy_config`` (:meth:`pf_gym.rl.theta_policy.ThetaPolicyEnv.policy_config`)
POLICY_CONFIG_KEYS = ("decision_period", "v_range", "k_theta", "kp", "kv", "lambda_switch", "feature_dim")


def check_policy_config(config) -> dict:
    """A θ-policy's stored ``policy_config`` checked field by field (``ValueError`` naming the field and what it must be)."""
    where = "the model's θ-policy config"
    if not isinstance(config, dict):
        raise ValueError(f"{where} must be a dict with keys {list(POLICY_CONFIG_KEYS)}, got {shown(config)}")
    missing = [k for k in POLICY_CONFIG_KEYS if k not in config]
    if missing:
        raise ValueError(f"{where} lacks {missing} (has {sorted(config)}); save the model with pf_gym.rl.save_model")
    out = dict(config)
    try:
        out["v_range"] = check_v_range(config["v_range"])
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    out["decision_period"] = positive_number(config["decision_period"], f"{where}: decision_period", why=" (s)")
    out["k_theta"] = positive_number(config["k_theta"], f"{where}: k_theta")
    out["feature_dim"] = integer(config["feature_dim"], f"{where}: feature_dim", lo=1)
    for k in ("lambda_switch", "preview"):
        out[k] = boolean(config.get(k, False), f"{where}: {k}")
    return out


def observation_rows(observation) -> np.ndarray:
    """``observation`` as float64 ``(31,)`` or ``(N, 31)``, finite (``ValueError`` saying what it must be)."""
    obs = float_array(observation)
    if obs is None or obs.ndim not in (1, 2) or obs.shape[-1] != OBS_DIM:
        shape = "" if obs is None else f" (shape {obs.shape})"
        raise ValueError(
            f"observation must be real numbers of shape ({OBS_DIM},) or (N, {OBS_DIM}), got {shown(observation)}{shape}"
        )
    if not np.all(np.isfinite(obs)):
        raise ValueError("observation must be finite")
    return obs


def episode_starts(episode_start, n: int) -> np.ndarray | None:
    """``episode_start`` as ``n`` booleans (one per observation row), or ``None``; else ``ValueError``."""
    if episode_start is None:
        return None
    a = np.asarray(episode_start)
    if a.dtype.kind not in "biuf" or a.size != n or a.ndim > 1:
        raise ValueError(
            f"episode_start must be None or {n} booleans, one per observation row, got {shown(episode_start)} "
            f"(shape {a.shape}, dtype {a.dtype})"
        )
    return a.reshape(-1).astype(bool)


def _meta_vector(meta: dict, key: str, n: int, positive: bool = False) -> np.ndarray:
    a = float_array(meta.get(key))
    if a is None or a.shape != (n,) or not np.all(np.isfinite(a)) or (positive and not np.all(a > 0)):
        what = "positive finite" if positive else "finite"
        raise ValueError(f"the model's metadata: {key} must be {n} {what} numbers, got {shown(meta.get(key))}")
    return a


class LearnedThetaController:
    """A trained θ-policy driving ``PoseFollowing-v0`` through the pose-following law.

    Every ``decision_period`` (per row) it computes the :class:`ThetaFeatures`
    of the observation, asks the policy for an action ``a``, maps it with
    :func:`theta_command` to a θ̇ command ``v`` and holds it; at every control
    period it returns ``[f, τ, θ̈]`` from :class:`InnerLoop` (the law of eqs.
    8–10 with ``θ̈ = −kθ (θ̇ − v)``) -- the same code, in the same order, as
    ``ThetaPolicy-v0``, so a policy behaves identically here and in training.

    Rows are independent episodes (``episode_start`` restarts the marked ones).
    The memory (features, held commands) stays inside the controller; the
    returned ``state`` is each row's count of control periods since its episode
    start -- never ``None``, which also tells batch runners (``pf_gym.bench``)
    not to drop finished rows from the batch under it.
    """

    def __init__(self, model, env, config: dict):
        self.policy = model
        config = check_policy_config(config)
        self.config = dict(config)
        preview = config["preview"]
        dim = FEATURE_DIM + (PREVIEW_DIM if preview else 0)
        if int(config.get("feature_dim", -1)) != dim:
            raise ValueError(
                f"the model's θ-policy config has feature_dim {config.get('feature_dim')!r}, "
                f"this pf_gym computes {dim} features (preview={preview})"
            )
        obs_shape = getattr(model.observation_space, "shape", None)
        if obs_shape != (dim,) or getattr(model.action_space, "shape", None) != (1,):
            raise ValueError(
                f"a θ-policy must map ({dim},) features to a (1,) action, "
                f"got {obs_shape} -> {getattr(model.action_space, 'shape', None)}"
            )
        self.v_range = config["v_range"]
        try:
            self.loop = InnerLoop(
                env, kp=config["kp"], kv=config["kv"], k_theta=config["k_theta"], lambda_switch=config["lambda_switch"]
            )
            self.k = decision_steps(config["decision_period"], self.loop.plant.dt)
        except (TypeError, ValueError) as e:
            raise ValueError(f"the model's θ-policy config: {e}") from None
        self.features = ThetaFeatures(self.loop.plant, action_high(env), self.v_range[1], preview=preview)
        self._count = None
        self._v = None

    def reset(self) -> None:
        """Forget the episode: the next ``predict`` starts new ones."""
        self._count = None

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = observation_rows(observation)
        single = obs.ndim == 1
        o = obs[None] if single else obs
        n = o.shape[0]
        starts = episode_starts(episode_start, n)
        if self._count is None or self._count.shape[0] != n:
            self.features.reset(o)
            self._count = np.zeros(n, dtype=np.int64)
            self._v = np.zeros(n)
        elif starts is not None:
            rows = np.flatnonzero(starts)
            if rows.size:
                self.features.reset(o, rows)
                self._count[rows] = 0
        rows = np.flatnonzero(self._count % self.k == 0)
        if rows.size:
            feats = self.features(o, rows)
            a, _ = self.policy.predict(feats, deterministic=deterministic)
            self._v[rows] = theta_command(a, self.v_range)
        action = self.loop(o, self._v)
        self.features.record(o, action)
        self._count += 1
        return (action[0] if single else action), self._count.copy()

    def __repr__(self):
        return f"LearnedThetaController(v_range={self.v_range}, decision_period={self.config['decision_period']})"


class SB3Controller:
    """A full-action SB3 policy trained on ``RescaleAction(PoseFollowing-v0, −1, 1)``.

    The observation is divided by the stored ``obs_scale`` (as in training), and
    the policy's ``[−1, 1]⁷`` action is mapped back to the physical bounds of
    the training env: ``u = low + (a + 1)/2 · (high − low)``.
    """

    def __init__(self, model, meta: dict):
        self.policy = model
        self.obs_scale = _meta_vector(meta, "obs_scale", OBS_DIM, positive=True)
        self.low = _meta_vector(meta, "action_low", NU)
        self.high = _meta_vector(meta, "action_high", NU)
        if not np.all(self.low <= self.high):
            raise ValueError(f"the model's metadata: action_low must be <= action_high entrywise, got {self.low} and {self.high}")
        if self.obs_scale.shape != getattr(model.observation_space, "shape", None):
            raise ValueError(
                f"the model's metadata does not match its policy: obs_scale has shape {self.obs_scale.shape}, "
                f"the policy observes {getattr(model.observation_space, 'shape', None)}"
            )

    def reset(self) -> None:
        """Memoryless (kept for the common interface)."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = observation_rows(observation)
        a, _ = self.policy.predict((obs / self.obs_scale).astype(np.float32), deterministic=deterministic)
        a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
        return self.low + 0.5 * (a + 1.0) * (self.high - self.low), state

    def __repr__(self):
        return "SB3Controller()"


class ResidualController:
    """A trained residual policy on its base controller, driving ``PoseFollowing-v0`` (``Residual-v0``'s loop).

    At every control period the base controller (recorded in the model's
    metadata: ``policy_config["base"] = {"spec", "params"}``) computes
    ``u_base`` from the observation; every ``decision_period`` (per row) the
    policy sees the :class:`ThetaFeatures` and the base action
    (:func:`~pf_gym.rl.residual.base_observation_rows`) and sets the correction
    ``Δ`` (:func:`~pf_gym.rl.residual.correction_rows`), held in between; the
    action is ``u_base + Δ`` -- the same code, in the same order, as
    ``Residual-v0``. ``resolve(spec, env, **params)`` builds a base that is not
    a built-in name (the harness's :func:`pf_gym.bench.run.controllers.resolve`).

    Rows are independent episodes (``episode_start`` restarts the marked ones);
    the returned ``state`` is each row's count of control periods since its
    episode start (never ``None``: batch runners keep the rows in place).
    ``provenance`` holds the model's path and sha256 and the base.
    """

    def __init__(self, model, env, config: dict, resolve=None, provenance: dict | None = None):
        self.policy = model
        self.config = dict(config)
        if int(config.get("obs_dim", -1)) != RESIDUAL_OBS_DIM:
            raise ValueError(
                f"the model's residual config has obs_dim {config.get('obs_dim')!r}, this pf_gym computes {RESIDUAL_OBS_DIM}"
            )
        dim = int(config["action_dim"])
        if getattr(model.observation_space, "shape", None) != (RESIDUAL_OBS_DIM,) or getattr(
            model.action_space, "shape", None
        ) != (dim,):
            raise ValueError(
                f"a residual policy must map ({RESIDUAL_OBS_DIM},) observations to a ({dim},) action, got "
                f"{getattr(model.observation_space, 'shape', None)} -> {getattr(model.action_space, 'shape', None)}"
            )
        base = config["base"]
        if not isinstance(base, dict) or not isinstance(base.get("spec"), str):
            raise ValueError(f"the model's metadata names no base controller spec (policy_config['base'] = {base!r})")
        self.base_spec, self.base_params = base["spec"], dict(base.get("params") or {})
        self.base = make_base(self.base_spec, env, self.base_params, resolve)
        self.plant = plant_of_env(env)
        self.maps = Tables(self.plant)
        self.bounds = np.array([config["force_bound"], config["torque_bound"], config["theta_ddot_bound"]], dtype=np.float64)
        self.dim = dim
        self.k = decision_steps(float(config["decision_period"]), self.plant.dt)
        from pf_gym.rl.full_action import V_REF

        self.features = ThetaFeatures(self.plant, action_high(env), V_REF)
        self.provenance = dict(provenance or {}, base={"spec": self.base_spec, "params": self.base_params})
        self._count = None
        self._corr = None
        self._base_state = None

    def reset(self) -> None:
        """Forget the episode: the next ``predict`` starts new ones."""
        self._count = None
        if hasattr(self.base, "reset"):
            self.base.reset()

    def correction(self, features, obs, rows, deterministic: bool = True) -> np.ndarray:
        """The world-frame corrections ``(len(rows), 7)`` the policy sets for observation rows ``rows`` given their features."""
        a, _ = self.policy.predict(features, deterministic=deterministic)
        a = np.clip(np.asarray(a, dtype=np.float64).reshape(len(rows), self.dim), -1.0, 1.0)
        out = np.zeros((obs.shape[0], 7))
        self.maps.correction(a, obs, rows, self.bounds, out)
        return out[rows]

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        o = np.ascontiguousarray(obs[None] if single else obs)
        if o.ndim != 2:
            raise ValueError(f"observation must have shape (31,) or (N, 31), got {obs.shape}")
        if not np.all(np.isfinite(o)):
            raise ValueError("observation must be finite")
        n = o.shape[0]
        starts = episode_starts(episode_start, n)  # checked before any state changes (a wrong length is a ValueError)
        es = np.zeros(n, dtype=bool)
        if self._count is None or self._count.shape[0] != n:
            self.features.reset(o)
            self._count = np.zeros(n, dtype=np.int64)
            self._corr = np.zeros((n, 7))
            self._base_state = None
            es[:] = True
        elif starts is not None:
            rows = np.flatnonzero(starts)
            if rows.size:
                self.features.reset(o, rows)
                self._count[rows] = 0
                es[rows] = True
        u, self._base_state = self.base.predict(o, state=self._base_state, episode_start=es, deterministic=True)
        u = np.asarray(u, dtype=np.float64).reshape(n, 7)
        rows = np.flatnonzero(self._count % self.k == 0)
        if rows.size:
            feats = np.empty((rows.size, RESIDUAL_OBS_DIM), dtype=np.float32)
            feats[:, :O_BASE] = self.features(o, rows)
            feats[:, O_BASE:] = self.maps.base_observation(o, u, rows)
            self._corr[rows] = self.correction(feats, o, rows, deterministic)
        action = u + self._corr
        self.features.record(o, action)
        self._count += 1
        return (action[0] if single else action), self._count.copy()

    def __repr__(self):
        return f"ResidualController(base={self.base_spec!r}, params={self.base_params}, bounds={self.bounds.tolist()})"


def residual(env, path: str):
    """A trained residual policy for ``env`` -- a factory the harness takes as the module spec
    ``pf_gym.rl.controllers:residual`` with ``params = {path = "..."}`` (built-in base controllers only)."""
    return load_controller("residual", path, env)


def load_controller(kind: str, path, env, resolve=None):
    """A controller for ``env`` (a ``PoseFollowing-v0`` env or vector env) from a saved model.

    ``kind``: ``"learned-theta"`` (``path=None`` → the shipped
    :func:`shipped_model_path`), ``"sb3"`` (a full-action model; ``path``
    required) or ``"residual"`` (a residual policy on the base controller its
    metadata records; ``path`` required; ``resolve(spec, env, **params)``
    builds a base that is not a built-in controller name). A missing file
    raises ``FileNotFoundError`` naming it; missing SB3 an ``ImportError``
    saying ``pip install pf_gym[rl]``.
    """
    if kind not in ("learned-theta", "sb3", "residual"):
        raise ValueError(f"kind must be 'learned-theta', 'sb3' or 'residual', got {kind!r}")
    if path is None:
        if kind != "learned-theta":
            raise ValueError(f"kind {kind!r} needs the path of a saved model ({kind}:PATH)")
        path = shipped_model_path()
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no saved model at {path!r}")
    require_sb3()
    model, meta = load_model(path)
    if kind != meta.get("kind") and "residual" in (kind, meta.get("kind")):
        raise ValueError(f"{path!r} holds a {meta.get('kind')!r} model, not a {kind!r} one (use {meta.get('kind')}:PATH)")
    if kind == "residual":
        prov = {"path": os.path.abspath(path), "sha256": file_sha256(path)}
        return ResidualController(model, env, meta["policy_config"], resolve=resolve, provenance=prov)
    if kind == "learned-theta":
        if meta.get("kind") != "learned-theta":
            raise ValueError(f"{path!r} holds a {meta.get('kind')!r} model, not a θ-policy (use sb3:PATH)")
        return LearnedThetaController(model, env, meta["policy_config"])
    if meta.get("kind") != "sb3":
        raise ValueError(f"{path!r} holds a {meta.get('kind')!r} model, not a full-action one (use learned-theta:PATH)")
    return SB3Controller(model, meta)


# ----------------------------------------------------------------------------- evaluation
