"""The controller protocol and the shared machinery of the hand-designed controllers.

The protocol -- what the harness (``pf_gym.bench``), ``pf-gym bench`` and any
SB3 tool accept, for these controllers and for a user's own:

* ``action, state = controller.predict(observation, state=None, episode_start=None, deterministic=True)``
  (Stable-Baselines3's policy interface), ``action`` the 7 numbers ``[f, τ, θ̈]``;
* optionally ``reset()``, called at the start of each batch of episodes;
* optionally a batch: ``observation`` ``(N, obs_dim)`` → actions ``(N, 7)``, one
  row per episode (``episode_start`` marks the rows that just started);
  ``batched = True``/``False`` declares it, otherwise the harness tries;
  a per-observation controller gets its own instance per episode;
* a class or factory is called as ``factory(env, **params)`` and reads the
  model it needs -- mass, inertia, reference table, timing law -- from the
  env's typed plant (:func:`pf_gym.envs.plant_of`: the nominal
  :class:`~pf_gym.model.plant.Plant`, through wrappers and vector envs), never
  from the simulator's ground truth;
* optionally ``tunable = {name: (low, high, "log" | "linear") | [choices]}``,
  the parameters a tuner may search.

The harness names a controller by a spec: a built-in name, ``package.module:attr``,
``path/to/file.py:attr`` or an entry point of the group ``pf_gym.controllers``
(:mod:`pf_gym.bench.run.controllers`). The controllers here accept one
observation or a batch and use only the physical state ``obs[..., :NX]``
(15 entries).
"""

from __future__ import annotations

import abc
import math

import numba as nb
import numpy as np

from baselines.profiles import LAW_WIDTH, MODE_CLOCK, MODE_EXTERNAL, Profile, law_row, make_profile, task_pace
from pf_gym._validate import finite_number, float_array, shown
from pf_gym._validate import positive_number as positive
from pf_gym.algebra.compiled import NJIT, specialisation
from pf_gym.envs import plant_of
from pf_gym.model.dynamics import NU, NX, THETA, THETA_DOT, P
from pf_gym.model.plant import Plant

#: the parameters of a compiled control law, as one named record (:func:`law_params`)
LAW_PARAMS = np.dtype(
    [
        ("mass", "f8"),
        ("gravity", "f8", (3,)),
        ("J", "f8", (3, 3)),
        ("Jinv", "f8", (3, 3)),
        ("kp", "f8", (8,)),
        ("kv", "f8", (8,)),
        ("k_theta", "f8"),
        ("law", "f8", (LAW_WIDTH,)),
        ("lambda_switch", "b1"),
        ("lookahead_dt", "f8"),
        ("theta0", "f8"),
        ("h", "f8"),
    ]
)


def law_params(plant: Plant, *, kp, kv, k_theta: float, law, lambda_switch: bool, lookahead_dt: float = 0.0) -> np.ndarray:
    """A one-element :data:`LAW_PARAMS` record: the plant's nominal model (mass, gravity, J), the gains, the law row and the table grid."""
    prm = np.zeros(1, dtype=LAW_PARAMS)
    c = prm[0]
    c["mass"] = plant.mass
    c["gravity"] = plant.gravity
    c["J"] = plant.inertia
    c["Jinv"] = plant.inertia_inv
    c["kp"], c["kv"] = kp, kv
    c["k_theta"] = k_theta
    c["law"] = law
    c["lambda_switch"] = bool(lambda_switch)
    c["lookahead_dt"] = lookahead_dt
    c["theta0"], c["h"] = plant.table.theta0, plant.table.h
    return prm


#: scalar slots of a dual vector gain ``[0, k_r | 0, k_d]`` (unused) and its rotational / translational entries
GAIN_ROT = slice(1, 4)
GAIN_TRANS = slice(5, 8)


def dual_gain(value, name: str) -> np.ndarray:
    """A gain as an 8-vector ``[0, k_r | 0, k_d]`` from a scalar, 2 numbers (k_r, k_d), 6 numbers or 8."""
    a = float_array(value)
    if a is None:
        raise ValueError(f"{name} must be a scalar, 2 (rot, trans), 6 or 8 real numbers, got {shown(value)}")
    a = a.reshape(-1)
    g = np.zeros(8)
    if a.size == 1:
        g[GAIN_ROT], g[GAIN_TRANS] = a[0], a[0]
    elif a.size == 2:
        g[GAIN_ROT], g[GAIN_TRANS] = a[0], a[1]
    elif a.size == 6:
        g[GAIN_ROT], g[GAIN_TRANS] = a[:3], a[3:]
    elif a.size == 8:
        g[GAIN_ROT], g[GAIN_TRANS] = a[GAIN_ROT], a[GAIN_TRANS]
    else:
        raise ValueError(f"{name} must be a scalar, 2 (rot, trans), 6 or 8 numbers, got {value!r}")
    if not np.all(np.isfinite(g)) or np.any(g[GAIN_ROT] <= 0) or np.any(g[GAIN_TRANS] <= 0):
        raise ValueError(f"{name} must be positive and finite (Theorem 1, condition i), got {value!r}")
    return g


@nb.njit(**NJIT)
def first_non_finite_row(a):
    """Index of the first row of ``a`` (N, k) with a non-finite entry, or −1."""
    for i in range(a.shape[0]):
        for k in range(a.shape[1]):
            if not math.isfinite(a[i, k]):
                return i
    return -1


class CompiledController(abc.ABC):
    """Base class of the built-in laws: observation handling, the θ law, SB3's ``predict`` over a compiled kernel.

    It implements the controller protocol (:class:`pf_gym.envs.protocol.Controller`) for one observation and for a
    batch.

    Subclasses implement :meth:`_kernel_call`. The model is ``self.plant``
    (:class:`~pf_gym.model.plant.Plant`), read from the env at construction;
    ``self._law`` is the law row of the pose-parameter law.
    """

    #: whether the controller drives θ with the env's timing law instead of a profile
    uses_clock = False
    #: ``(kernel, table, parameters, its specialisation)`` of the last :meth:`_compiled` call
    _entry = None

    def __init__(self, env, profile=None, k_theta: float = 1.0, theta_law=None):
        self.plant: Plant = plant_of(env)
        self.k_theta = positive(k_theta, "k_theta")
        self.theta_law = theta_law
        if theta_law is not None and not callable(theta_law):
            raise TypeError(f"theta_law must be a callable state (15,) -> theta_ddot, got {theta_law!r}")
        self.profile: Profile | None = None
        if self.uses_clock or (self.plant.timing_law is not None and theta_law is None and profile is None):
            self._law = law_row(MODE_CLOCK)
        elif theta_law is not None:
            self._law = law_row(MODE_EXTERNAL)
        else:
            self.profile = make_profile(task_pace(env) if profile is None else profile)
            row = self.profile.kernel_row()
            self._law = row if row is not None else law_row(MODE_EXTERNAL)
        self._uzero = np.zeros(1)

    @abc.abstractmethod
    def _kernel_call(self, x: np.ndarray, uext: np.ndarray, out: np.ndarray) -> int:
        """Write the actions of the rows of ``x`` (C-contiguous ``(N, ≥15)``; only the state columns are read) to ``out``.

        ``uext`` is the per-row ``U_θ`` of an external law (unused otherwise).
        Returns the index of the first row with a non-finite state, or −1.
        """

    def _compiled(self, kernel, x, uext, out, data, prm) -> int:
        """``kernel(x, uext, out, data, prm)`` through its compiled specialisation, without numba's dispatch
        (:func:`pf_gym.algebra.compiled.specialisation`; about 0.4 µs of a single observation's ``predict``).

        ``x``, ``uext`` and ``out`` are the C-contiguous float64 arrays :meth:`predict` makes, of 2, 1 and 2
        dimensions; the specialisation is found again whenever the kernel, the table or the parameter record is
        another object.
        """
        e = self._entry
        if e is None or e[0] is not kernel or e[1] is not data or e[2] is not prm:
            e = self._entry = (kernel, data, prm, specialisation(kernel, x, uext, out, data, prm))
        return e[3](x, uext, out, data, prm)

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_entry"] = None  # compiled code does not pickle: found again at the first call
        return state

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
            u = np.array([self._theta_law_value(row) for row in x])
            what = "theta_law"
        else:
            th, thd = x[:, THETA], x[:, THETA_DOT]
            ref = self.plant.reference
            thc = np.clip(th, ref.theta0, ref.thetaf)
            if self.profile.depends_on == "distance":
                delta = ref.transverse_distance(x[:, P], thc) ** 2
                u = -self.k_theta * (thd - self.profile.value(delta))
            else:
                u = -self.k_theta * (thd - self.profile.value(thc)) + thd * self.profile.derivative(thc)
            what = f"the profile {self.profile!r}"
        bad = np.flatnonzero(~np.isfinite(u))
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"{what} gave a non-finite theta_ddot U_theta = {float(u[i])} at the state of row {i}: {x[i].tolist()}"
            )
        return u

    def _theta_law_value(self, row: np.ndarray) -> float:
        v = self.theta_law(row)
        try:
            return finite_number(v, "theta_law's value") if not isinstance(v, float) else v
        except ValueError:
            raise ValueError(
                f"theta_law must return a real number (theta_ddot), got {shown(v)} at the state {row.tolist()}"
            ) from None

    def reset(self) -> None:  # noqa: B027 - optional in the protocol; these controllers are memoryless
        """The hand-designed controllers are memoryless; kept for the common interface."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3's policy interface: the action(s) for ``observation`` ``(obs_dim,)`` or ``(N, obs_dim)``.

        Only the state ``obs[..., :NX]`` (15 entries) is read, so an observation of the
        PoseFollowing env (31) or a bare state (15) both work. ``state`` is
        returned unchanged (the controllers are memoryless).
        """
        obs = observation
        if type(obs) is not np.ndarray or obs.dtype != np.float64:
            obs = float_array(observation)  # no strings, booleans, complex numbers, ragged lists
            if obs is None:
                raise ValueError(
                    f"observation must be real numbers of shape (obs_dim,) or (N, obs_dim), got {shown(observation)}"
                )
        single = obs.ndim == 1
        if single:
            obs = obs[None]
        if obs.ndim != 2 or obs.shape[1] < NX:
            raise ValueError(
                f"observation must have shape (obs_dim,) or (N, obs_dim) with obs_dim >= {NX}, got {np.shape(observation)}"
            )
        obs = np.ascontiguousarray(obs)
        out = np.empty((obs.shape[0], NU))
        bad = self._kernel_call(obs, self._external_u(obs), out)
        if bad >= 0:
            raise ValueError(f"observation must be finite; row {bad} has {obs[bad, :NX].tolist()}")
        bad = first_non_finite_row(out)
        if bad >= 0:
            raise ValueError(
                f"{type(self).__name__} computed a non-finite action {out[bad].tolist()} for observation row {bad} "
                f"(state {obs[bad, :NX].tolist()}): the state is too far out for the law in floating point "
                "(or the gains and profile are too large)"
            )
        return (out[0] if single else out), state


def __getattr__(name):
    if name == "Controller":  # the class's name before it said what it is
        import warnings

        warnings.warn(
            "baselines.base.Controller is now baselines.base.CompiledController "
            "(the protocol every controller follows is pf_gym.Controller)",
            DeprecationWarning,
            stacklevel=2,
        )
        return CompiledController
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
