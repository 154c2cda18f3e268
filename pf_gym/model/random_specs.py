"""Disturbances drawn per episode that are more than a pulse: a smooth random wind and a model mismatch.

* :class:`RandomWind` (``type = "random_wind"``) -- a smooth, seeded random force
  ``f_w(t)`` (world frame), a stationary Gaussian process per axis, evaluated in
  the kernel from rows of the layout ``WIND_*`` (:func:`wind_force`);
* :class:`ModelMismatch` (``type = "model_mismatch"``) -- the simulated body's
  mass and full inertia matrix differ from the nominal plant (which controllers
  read), drawn at each reset.

Also the shared field validators of the disturbance specs (:func:`vec3`, :func:`std3`,
:func:`interval`). Every draw uses the generator it is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numba as nb
import numpy as np

from pf_gym._validate import finite_number, float_array, integer, positive_number, shown, vector

# --- wind row layout (rows of the kernel's ``wind`` array: one cosine of one axis each) -------
WIND_AXIS = 0  #: world axis (0, 1, 2) the row adds to
WIND_AMP = 1  #: amplitude (N)
WIND_OMEGA = 2  #: angular frequency (rad/s)
WIND_PHASE = 3  #: phase (rad)
WIND_WIDTH = 4


def vec3(value, name: str) -> tuple:
    return tuple(float(v) for v in vector(value, 3, name))


#: the largest noise standard deviation accepted (SI units: N, N·m, m, m/s, rad, rad/s). A million
#: is far beyond any sensor or actuator, and keeps every draw (and the errors computed from a noisy
#: observation, products of such entries) finite: with ``std ≤ 1e6`` no sum or product overflows
MAX_STD = 1e6
#: the shortest ``random_wind.time_scale`` (s): a nanosecond (its frequencies ``~ N(0, 1/time_scale²)`` stay finite)
MIN_TIME_SCALE = 1e-9


def std3(value, name: str) -> tuple:
    a = float_array(value)
    if a is not None and a.shape in ((), (1,)):
        a = np.broadcast_to(a.reshape(()), (3,))
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > MAX_STD):
        raise ValueError(f"{name} must be a non-negative number or 3 of them, each <= {MAX_STD:g}, got {shown(value)}")
    return tuple(float(v) for v in a)


def interval(value, name: str, positive: bool = False) -> tuple:
    a = float_array(value)
    if a is None or a.shape != (2,) or not np.all(np.isfinite(a)) or a[1] < a[0]:
        raise ValueError(f"{name} must be an interval (lo, hi) of finite numbers with lo <= hi, got {shown(value)}")
    if positive and a[0] < 0:
        raise ValueError(f"{name} must be non-negative, got {shown(value)}")
    return float(a[0]), float(a[1])


@nb.njit(inline="always")
def wind_force(rows, t):
    """``f_w(t)`` (world, 3-tuple): the sum over ``rows`` (layout ``WIND_*``) of ``amp · cos(ω t + φ)`` on each row's axis."""
    f0 = 0.0
    f1 = 0.0
    f2 = 0.0
    for j in range(rows.shape[0]):
        r = rows[j]
        v = r[WIND_AMP] * math.cos(r[WIND_OMEGA] * t + r[WIND_PHASE])
        a = int(r[WIND_AXIS])
        if a == 0:
            f0 += v
        elif a == 1:
            f1 += v
        else:
            f2 += v
    return f0, f1, f2


@dataclass(frozen=True)
class RandomWind:
    """A smooth random wind force (world frame, N), drawn anew at each reset.

    Per axis ``k``, with ``H = harmonics``::

        f_k(t) = mean_k + std_k √(2/H) Σ_{j<H} cos(ω_kj t + φ_kj),   ω_kj ~ N(0, 1/time_scale²),  φ_kj ~ U(0, 2π)

    -- random Fourier features of a stationary process with the
    squared-exponential covariance ``std_k² exp(−Δt² / (2 time_scale²))``
    (Rahimi & Recht, 2007). Over episodes, ``f_k(t)`` has mean ``mean_k`` and
    exactly that covariance at every ``t`` (for any ``H``; it tends to a Gaussian
    process as ``H`` grows); within an episode it is a smooth (C∞) function of
    ``t``, evaluated at the start of each control period and held over it like
    the action. Axes are independent. Draws per reset: for each axis with
    ``std_k > 0``, ``H`` frequencies then ``H`` phases.
    """

    mean: Sequence[float] = (0.0, 0.0, 0.0)
    std: Any = 1.0
    time_scale: float = 1.0
    harmonics: int = 16

    def __post_init__(self):
        object.__setattr__(self, "mean", vec3(self.mean, "random_wind.mean"))
        object.__setattr__(self, "std", std3(self.std, "random_wind.std"))
        ts = positive_number(self.time_scale, "random_wind.time_scale", lo=MIN_TIME_SCALE, why=" (s)")
        object.__setattr__(self, "time_scale", ts)
        object.__setattr__(self, "harmonics", integer(self.harmonics, "random_wind.harmonics", lo=1, hi=4096))

    @property
    def n_rows(self) -> int:
        """Rows of the wind layout it fills: one per harmonic of each axis with ``std > 0``, one per non-zero mean."""
        return self.harmonics * sum(s > 0 for s in self.std) + sum(m != 0 for m in self.mean)

    def rows(self, rng: np.random.Generator) -> np.ndarray:
        """This episode's rows (layout ``WIND_*``)."""
        out = []
        for k in range(3):
            if self.mean[k] != 0:
                out.append((k, self.mean[k], 0.0, 0.0))
            if self.std[k] > 0:
                h = self.harmonics
                omega = rng.normal(0.0, 1.0 / self.time_scale, h)
                phase = rng.uniform(0.0, 2.0 * math.pi, h)
                amp = self.std[k] * math.sqrt(2.0 / h)
                out.extend((k, amp, w, ph) for w, ph in zip(omega, phase))
        return np.array(out, dtype=np.float64).reshape(-1, WIND_WIDTH)


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation matrix about the unit ``axis`` by ``angle``."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


@dataclass(frozen=True)
class ModelMismatch:
    """The simulated body differs from the nominal plant; drawn at each reset, hidden from controllers.

    With the nominal inertia ``J = V diag(λ) Vᵀ`` (principal axes ``V``, moments ``λ``)::

        m_true = m · U(mass_range)
        J_true = (R V) diag(s ⊙ λ) (R V)ᵀ,   s_k ~ U(inertia_range) independently,

    ``R`` a rotation of the principal axes about a uniformly random axis by an
    angle ``~ U(0, max_axis_angle)`` (rad). ``J_true`` is symmetric positive
    definite and, once the axes turn, has off-diagonal terms even when ``J`` is
    isotropic. (Draws are not checked against the triangle inequality of
    principal moments; with ranges within ±30 % of an isotropic ``J`` it always
    holds.) Draws per reset: the mass scale, the three moment scales, the axis
    (3 normals), the angle. The env reports the episode's values in ``info``
    (``episode_mass``, ``episode_inertia``) for analysis; controllers read only
    the nominal :class:`~pf_gym.model.plant.Plant`.
    """

    mass_range: Sequence[float] = (0.7, 1.3)
    inertia_range: Sequence[float] = (0.7, 1.3)
    max_axis_angle: float = math.pi

    def __post_init__(self):
        for f in ("mass_range", "inertia_range"):
            lo, hi = interval(getattr(self, f), f"model_mismatch.{f}")
            if lo <= 0:
                raise ValueError(f"model_mismatch.{f} must be positive, got {getattr(self, f)!r}")
            object.__setattr__(self, f, (lo, hi))
        a = finite_number(self.max_axis_angle, "model_mismatch.max_axis_angle")
        if not 0.0 <= a <= math.pi:
            raise ValueError(f"model_mismatch.max_axis_angle must lie in [0, pi], got {self.max_axis_angle!r}")
        object.__setattr__(self, "max_axis_angle", a)

    def sample(self, rng: np.random.Generator) -> tuple:
        """``(mass_scale, moment_scales (3,), R (3, 3))`` of one episode."""
        ms = rng.uniform(*self.mass_range)
        s = rng.uniform(*self.inertia_range, 3)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        return ms, s, _rotation(axis, rng.uniform(0.0, self.max_axis_angle))


def mismatched_inertia(inertia: np.ndarray, scales: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """``(R V) diag(s ⊙ λ) (R V)ᵀ`` for ``J = V diag(λ) Vᵀ`` (:class:`ModelMismatch`), exactly symmetric."""
    lam, v = np.linalg.eigh(inertia)
    w = rotation @ v
    j = (w * (lam * scales)) @ w.T
    return 0.5 * (j + j.T)
