"""Trained Stable-Baselines3 policies as pf_gym controllers (training helpers: :mod:`pf_gym.rl.training`).

The harness loads a controller with :func:`load_controller`::

    ctrl = pf_gym.rl.load_controller("learned-theta", None, env)   # the shipped θ-policy
    ctrl = pf_gym.rl.load_controller("learned-theta", "runs/.../model.zip", env)
    ctrl = pf_gym.rl.load_controller("sb3", "runs/.../model.zip", env)  # full 7-D action

Every controller acts on ``PoseFollowing-v0`` observations (``(31,)`` or
``(N, 31)``) and returns its 7-D physical action through SB3's
``predict(obs, state=None, episode_start=None, deterministic=True)``, like the
hand-designed ones in :mod:`baselines`; call ``reset()`` at each episode start
(or pass ``episode_start``).

Stable-Baselines3 and PyYAML are optional (``pip install pf_gym[rl]``): they are
imported inside the functions that need them, never at ``import pf_gym``.

Models saved with :func:`save_model` carry a ``pf_gym_meta`` attribute (stored
in the zip's ``data`` JSON): the algorithm, the env id and keywords, and for a
θ-policy the :meth:`~pf_gym.envs.theta_policy.ThetaPolicyEnv.policy_config`
(decision period, action mapping, inner-law gains) that
:class:`LearnedThetaController` needs to behave exactly as in training.
"""

from __future__ import annotations

import importlib.resources
import json
import math
import os
import zipfile

import numpy as np

from ..bench.score import composite_score
from ..bench.stats import summarize
from ..envs.theta_features import FEATURE_DIM, InnerLoop, ThetaFeatures, action_high, decision_steps, theta_command

RL_EXTRA_HINT = "pip install pf_gym[rl]"
ALGOS = ("ppo", "sac")
THETA_ENV_ID = "pf_gym/ThetaPolicy-v0"
FULL_ENV_ID = "pf_gym/PoseFollowing-v0"
#: divisors of the 31 ``PoseFollowing-v0`` observation entries for full-action policies
#: (p /5 m, ṗ /2 m/s, q, ω /2 rad/s, θ, θ̇ /0.1, q̂_e, ω̂_e /2)
FULL_OBS_SCALE = tuple([5.0] * 3 + [2.0] * 3 + [1.0] * 4 + [2.0] * 3 + [1.0, 0.1] + [1.0] * 8 + [2.0] * 8)


def _sb3():
    try:
        import stable_baselines3
    except ImportError as e:
        raise ImportError(f"this needs Stable-Baselines3 and PyYAML: {RL_EXTRA_HINT} ({e})") from None
    return stable_baselines3


def algo_class(name: str):
    """The SB3 algorithm class of ``name`` (``"ppo"`` or ``"sac"``)."""
    sb3 = _sb3()
    key = str(name).lower()
    if key not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {name!r}")
    return {"ppo": sb3.PPO, "sac": sb3.SAC}[key]


def shipped_model_path() -> str:
    """Path of the pre-trained θ-policy shipped in ``pf_gym/data/``."""
    return str(importlib.resources.files("pf_gym") / "data" / "theta_policy.zip")


def read_meta(path: str) -> dict:
    """The ``pf_gym_meta`` of a saved model, read from its zip without loading it."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no saved model at {path!r}")
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError) as e:
        raise ValueError(f"{path!r} is not a Stable-Baselines3 model zip ({e})") from None
    meta = data.get("pf_gym_meta")
    if not isinstance(meta, dict):
        raise ValueError(f"{path!r} has no pf_gym metadata; save it with pf_gym.rl.save_model")
    return meta


def save_model(model, path: str, meta: dict) -> str:
    """Save ``model`` to ``path`` (``.zip``) with ``meta`` (JSON-serializable) attached as ``pf_gym_meta``."""
    model.pf_gym_meta = json.loads(json.dumps(meta))
    model.save(path)
    return str(path) if str(path).endswith(".zip") else f"{path}.zip"


def load_model(path: str):
    """``(model, meta)`` of a model saved with :func:`save_model` (on the CPU)."""
    meta = read_meta(path)
    cls = algo_class(meta.get("algo", ""))
    model = cls.load(path, device="cpu")
    return model, meta


# ----------------------------------------------------------------------------- controllers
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
        self.config = dict(config)
        if int(config.get("feature_dim", -1)) != FEATURE_DIM:
            raise ValueError(
                f"the model's θ-policy config has feature_dim {config.get('feature_dim')!r}, "
                f"this pf_gym computes {FEATURE_DIM} features"
            )
        obs_shape = getattr(model.observation_space, "shape", None)
        if obs_shape != (FEATURE_DIM,) or getattr(model.action_space, "shape", None) != (1,):
            raise ValueError(
                f"a θ-policy must map ({FEATURE_DIM},) features to a (1,) action, "
                f"got {obs_shape} -> {getattr(model.action_space, 'shape', None)}"
            )
        self.v_range = tuple(float(v) for v in config["v_range"])
        self.loop = InnerLoop(
            env, kp=config["kp"], kv=config["kv"], k_theta=config["k_theta"], lambda_switch=bool(config["lambda_switch"])
        )
        self.k = decision_steps(float(config["decision_period"]), self.loop.model["dt"])
        self.features = ThetaFeatures(self.loop.model, action_high(env), self.v_range[1])
        self._count = None
        self._v = None

    def reset(self) -> None:
        """Forget the episode: the next ``predict`` starts new ones."""
        self._count = None

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        o = obs[None] if single else obs
        if o.ndim != 2:
            raise ValueError(f"observation must have shape (31,) or (N, 31), got {obs.shape}")
        if not np.all(np.isfinite(o)):
            raise ValueError("observation must be finite")
        n = o.shape[0]
        if self._count is None or self._count.shape[0] != n:
            self.features.reset(o)
            self._count = np.zeros(n, dtype=np.int64)
            self._v = np.zeros(n)
        elif episode_start is not None:
            rows = np.flatnonzero(np.asarray(episode_start, dtype=bool).reshape(-1))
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
        self.obs_scale = np.asarray(meta["obs_scale"], dtype=np.float64)
        self.low = np.asarray(meta["action_low"], dtype=np.float64)
        self.high = np.asarray(meta["action_high"], dtype=np.float64)
        if self.obs_scale.shape != getattr(model.observation_space, "shape", None) or self.low.shape != (7,):
            raise ValueError("the model's metadata does not match a 31-dim observation / 7-D action policy")

    def reset(self) -> None:
        """Memoryless (kept for the common interface)."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float64)
        a, _ = self.policy.predict((obs / self.obs_scale).astype(np.float32), deterministic=deterministic)
        a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
        return self.low + 0.5 * (a + 1.0) * (self.high - self.low), state

    def __repr__(self):
        return "SB3Controller()"


def load_controller(kind: str, path, env):
    """A controller for ``env`` (a ``PoseFollowing-v0`` env or vector env) from a saved model.

    ``kind``: ``"learned-theta"`` (``path=None`` → the shipped
    :func:`shipped_model_path`) or ``"sb3"`` (a full-action model; ``path``
    required). A missing file raises ``FileNotFoundError`` naming it; missing
    SB3 an ``ImportError`` saying ``pip install pf_gym[rl]``.
    """
    if kind not in ("learned-theta", "sb3"):
        raise ValueError(f"kind must be 'learned-theta' or 'sb3', got {kind!r}")
    if path is None:
        if kind == "sb3":
            raise ValueError("kind 'sb3' needs the path of a saved full-action model (sb3:PATH)")
        path = shipped_model_path()
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no saved model at {path!r}")
    _sb3()
    model, meta = load_model(path)
    if kind == "learned-theta":
        if meta.get("kind") != "learned-theta":
            raise ValueError(f"{path!r} holds a {meta.get('kind')!r} model, not a θ-policy (use sb3:PATH)")
        return LearnedThetaController(model, env, meta["policy_config"])
    if meta.get("kind") != "sb3":
        raise ValueError(f"{path!r} holds a {meta.get('kind')!r} model, not a full-action one (use learned-theta:PATH)")
    return SB3Controller(model, meta)


# ----------------------------------------------------------------------------- evaluation
def run_episode(env, controller, seed=None, options=None) -> dict:
    """One ``PoseFollowing-v0`` episode under ``controller``: the composite score and its parts.

    ``int_transverse_distance`` is the trapezoidal ``∫ d⊥ dt`` over the control
    periods; ``failed`` is a divergence or not reaching ``θf`` before the time
    limit, and then ``completion_time`` is the time limit (as in :mod:`pf_gym.bench.score`).
    """
    obs, info = env.reset(seed=seed, options=options)
    controller.reset()
    dt = float(env.unwrapped.dt)
    d_prev = info["transverse_distance"]
    integral = 0.0
    while True:
        action, _ = controller.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        d = info["transverse_distance"]
        integral += 0.5 * dt * (d_prev + d)
        d_prev = d
        if terminated or truncated:
            break
    failed = bool(info["failure"]) or not terminated
    t_end = float(env.unwrapped.config.max_time) if failed else float(info["t"])
    return {
        "completion_time": t_end,
        "int_transverse_distance": integral,
        "failed": failed,
        "score": composite_score(t_end, integral, failed),
    }


def mean_ci(values) -> tuple:
    """``(mean, half-width)`` of the 95 % Student-t confidence interval of the mean (:func:`pf_gym.bench.stats.summarize`)."""
    s = summarize(values)
    if s["mean"] is None:
        return math.nan, math.nan
    if s["ci95_high"] is None:
        return s["mean"], math.nan
    return s["mean"], s["ci95_high"] - s["mean"]


def evaluate_theta_model(model, env_kwargs: dict, seeds, options=None) -> dict:
    """Score a θ-policy on ``ThetaPolicy-v0(**env_kwargs)`` episodes with the given reset ``seeds``."""
    import gymnasium as gym

    env = gym.make(THETA_ENV_ID, **env_kwargs)
    scores = []
    for s in seeds:
        obs, _ = env.reset(seed=int(s), options=options)
        while True:
            a, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(a)
            if terminated or truncated:
                break
        scores.append(info["score"])
    env.close()
    mean, half = mean_ci(scores)
    return {"mean_score": mean, "ci95": half, "scores": [float(s) for s in scores]}


# training helpers, re-exported for the scripts in experiments/
from .training import (
    build_model,
    load_hyperparams,
    make_vec_env,
    parse_dataclass,
    parse_env_kwargs,
    progress_callback,
    seeded_eval_callback,
    versions,
)  # noqa: E402
