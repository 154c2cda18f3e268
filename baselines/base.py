"""Shared machinery of the hand-designed controllers.

Every controller implements Stable-Baselines3's policy interface::

    action, state = controller.predict(obs, state=None, episode_start=None, deterministic=True)

for one observation ``(obs_dim,)`` or a batch ``(N, obs_dim)``, plus
``reset()``. It reads the model it needs -- mass, inertia, reference table,
timing law -- from the env it was made for (``env.unwrapped``, or the first
sub-env / the native vector env), never from the simulator's ground truth.
Only the physical state ``obs[..., :15]`` is used.
"""

from __future__ import annotations

import numpy as np

from pf_gym._validate import positive_number as positive
from pf_gym.dynamics import NU, NX

from .profiles import Profile, make_profile


def _model_from_config(cfg) -> dict:
    return {
        "mass": float(cfg.mass),
        "inertia": np.asarray(cfg.J, dtype=float),
        "table": cfg.table,
        "reference": cfg.ref,
        "dt": float(cfg.dt),
        "timing_law": cfg.timing_law,
    }


def env_model(env) -> dict:
    """``mass``, ``inertia``, ``table``, ``reference``, ``dt``, ``timing_law`` of an env or vector env."""
    candidates = [env, getattr(env, "unwrapped", None)]
    subs = getattr(env, "envs", None)
    if subs:
        candidates.append(subs[0].unwrapped)
    for c in candidates:
        if c is not None and hasattr(c, "reference") and hasattr(c, "config"):
            return _model_from_config(c.config)
    if callable(getattr(env, "get_attr", None)):  # e.g. AsyncVectorEnv: ask the first sub-env
        try:
            cfg = env.get_attr("config")[0]
        except Exception:
            cfg = None
        if cfg is not None and hasattr(cfg, "table") and hasattr(cfg, "ref"):
            return _model_from_config(cfg)
    raise ValueError(f"env must be a pf_gym PoseFollowing env (or a vector env of them), got {env!r}")


def dual_gain(value, name: str) -> np.ndarray:
    """A gain as an 8-vector ``[0, k_r | 0, k_d]`` from a scalar, 2 numbers (k_r, k_d), 6 numbers or 8."""
    a = np.asarray(value, dtype=np.float64).reshape(-1)
    if a.size == 1:
        g = np.array([0, a[0], a[0], a[0], 0, a[0], a[0], a[0]], dtype=float)
    elif a.size == 2:
        g = np.array([0, a[0], a[0], a[0], 0, a[1], a[1], a[1]], dtype=float)
    elif a.size == 6:
        g = np.array([0, *a[:3], 0, *a[3:]], dtype=float)
    elif a.size == 8:
        g = a.astype(float).copy()
        g[0] = g[4] = 0.0
    else:
        raise ValueError(f"{name} must be a scalar, 2 (rot, trans), 6 or 8 numbers, got {value!r}")
    if not np.all(np.isfinite(g)) or np.any(g[[1, 2, 3, 5, 6, 7]] <= 0):
        raise ValueError(f"{name} must be positive and finite (Theorem 1, condition i), got {value!r}")
    return g


# law row: [mode, kind, a0, a1, a2, a3]; mode 0 θ-profile, 1 δ-profile, 2 no θ̈ (timing law), 3 external U_θ
MODE_THETA, MODE_DISTANCE, MODE_CLOCK, MODE_EXTERNAL = 0, 1, 2, 3


class Controller:
    """Base class: observation handling, the θ law and the SB3 ``predict`` signature.

    Subclasses implement ``self._kernel_call(obs, law_row, uext, out)``: ``obs``
    is C-contiguous ``(N, ≥15)`` (only the state columns are read), and the call
    returns the index of the first row with a non-finite state, or −1.
    """

    #: whether the controller drives θ with the env's timing law instead of a profile
    uses_clock = False

    def __init__(self, env, profile="fast", k_theta: float = 1.0, theta_law=None):
        self.model = env_model(env)
        self.k_theta = positive(k_theta, "k_theta")
        self.theta_law = theta_law
        if theta_law is not None and not callable(theta_law):
            raise TypeError(f"theta_law must be a callable state (15,) -> theta_ddot, got {theta_law!r}")
        self.profile: Profile | None = None
        if self.uses_clock or (self.model["timing_law"] is not None and theta_law is None and profile is None):
            self._law = np.array([MODE_CLOCK, 0, 0, 0, 0, 0], dtype=float)
        elif theta_law is not None:
            self._law = np.array([MODE_EXTERNAL, 0, 0, 0, 0, 0], dtype=float)
        else:
            self.profile = make_profile(profile)
            row = self.profile.kernel_row()
            self._law = row if row is not None else np.array([MODE_EXTERNAL, 0, 0, 0, 0, 0], dtype=float)
        self._J = np.ascontiguousarray(self.model["inertia"])
        self._Jinv = np.ascontiguousarray(np.linalg.inv(self._J))
        t = self.model["table"]
        self._tab = (t.data, t.theta0, t.h)
        self._uzero = np.zeros(1)

    # -- θ law evaluated in Python (user profiles / laws) ------------------------
    def _external_u(self, obs: np.ndarray) -> np.ndarray:
        """``U_θ`` per row for the laws evaluated in Python (zeros, unused, otherwise)."""
        n = obs.shape[0]
        if self._law[0] != MODE_EXTERNAL:
            if self._uzero.shape[0] < n:
                self._uzero = np.zeros(n)
            return self._uzero
        x = obs[:, :NX]
        if not np.all(np.isfinite(x)):
            raise ValueError("observation must be finite")
        if self.theta_law is not None:
            return np.array([float(self.theta_law(row)) for row in x])
        th, thd = x[:, 13], x[:, 14]
        ref = self.model["reference"]
        if self.profile.depends_on == "distance":
            thc = np.clip(th, ref.theta0, ref.thetaf)
            delta = ref.transverse_distance(x[:, :3], thc) ** 2
            return -self.k_theta * (thd - self.profile.value(delta))
        thc = np.clip(th, ref.theta0, ref.thetaf)
        return -self.k_theta * (thd - self.profile.value(thc)) + thd * self.profile.derivative(thc)

    def reset(self) -> None:
        """The hand-designed controllers are memoryless; kept for the common interface."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3's policy interface: the action(s) for ``observation`` ``(obs_dim,)`` or ``(N, obs_dim)``.

        Only the state ``obs[..., :15]`` is read, so an observation of the
        PoseFollowing env (31) or a bare state (15) both work. ``state`` is
        returned unchanged (the controllers are memoryless).
        """
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if single:
            obs = obs[None]
        if obs.ndim != 2 or obs.shape[1] < NX:
            raise ValueError(
                f"observation must have shape (obs_dim,) or (N, obs_dim) with obs_dim >= {NX}, got {np.shape(observation)}"
            )
        obs = np.ascontiguousarray(obs)
        out = np.empty((obs.shape[0], NU))
        bad = self._kernel_call(obs, self._law, self._external_u(obs), out)
        if bad >= 0:
            raise ValueError(f"observation must be finite; row {bad} has {obs[bad, :NX].tolist()}")
        return (out[0] if single else out), state
