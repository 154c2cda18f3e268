"""The plant as a controller may know it: a typed, frozen description of the nominal model.

A :class:`Plant` holds every model value of ``PoseFollowing-v0`` once, in
canonical form: the mass, the 3×3 inertia (its inverse computed once), the
control period and its RK4 substeps, the reference and the interpolation table
the kernels evaluate, the action bounds, gravity, the action delay and the
timing law. The env builds it from its keywords (:class:`pf_gym.envs.config.TaskConfig`)
and publishes it as ``env.unwrapped.plant`` (and ``vector_env.plant``);
controllers read it through :func:`pf_gym.envs.plant_of`, whatever wraps the env.
What an *episode* asks (its time limit, the tolerance at θ's end, the arrival
and tube radii, the divergence bounds, the reward weights) is not the plant:
it is the env's :class:`~pf_gym.envs.rules.EpisodeRules` (``env.unwrapped.rules``,
:func:`pf_gym.envs.rules_of`).

The values are *nominal*: a disturbance that randomizes the mass or inertia per
episode (``mass_randomization``, ``model_mismatch``) changes the simulated body,
not this description, and neither the observation nor anything a controller is
given carries the episode's true values.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from pf_gym.model.dynamics import NU
from pf_gym.model.references.base import Reference
from pf_gym.model.references.table import ReferenceTable


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Plant:
    """Nominal model of the augmented rigid body (paper eq. 4) and its reference.

    Attributes
    ----------
    mass : float
        kg.
    inertia : ndarray (3, 3)
        Symmetric positive-definite inertia in the body frame, kg·m² (read-only).
    dt : float
        Control period (s): the action is held over it.
    substeps : int
        RK4 steps per control period.
    reference : Reference
        The geometric reference Γ (eq. 3).
    table : ReferenceTable
        The interpolation table of ``reference`` that the env's kernel evaluates;
        controllers should evaluate the reference through it too.
    action_high : ndarray (7,)
        Bounds ``|f_i| ≤ force_limit``, ``|τ_i| ≤ torque_limit``, ``|θ̈| ≤ theta_ddot_limit`` (read-only).
    timing_law : float or None
        ``T`` (s) when the env drives ``θ = θ_start + t/T`` (pose-tracking), else ``None``.
    gravity : ndarray (3,)
        Uniform gravity ``g`` (world frame, m/s²; zeros: the paper's free body):
        ``m p̈ = f + m g + f_dist`` (read-only).
    action_delay : int
        The plant applies the wrench ``(f, τ)`` chosen this many control periods
        earlier (``θ̈`` acts at once: it is the controller's own virtual input).
    force_norm_limit, torque_norm_limit : float or None
        ``‖f‖ ≤ F``, ``‖τ‖ ≤ T`` on top of the per-axis box (``None``: box only).

    ``max_time``, ``theta_tolerance``, ``arrival_radius`` and ``tube_radius``
    were attributes of the plant up to 0.x; they still read (with a
    ``DeprecationWarning``) from the rules of the env that built the plant.
    """

    mass: float
    inertia: np.ndarray
    dt: float
    substeps: int
    reference: Reference
    table: ReferenceTable
    action_high: np.ndarray
    timing_law: float | None = None
    gravity: np.ndarray = (0.0, 0.0, 0.0)
    action_delay: int = 0
    force_norm_limit: float | None = None
    torque_norm_limit: float | None = None
    #: the rules of the episode of the env that built this plant (only for the moved attributes' shims)
    _rules: object = field(default=None, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "inertia", _frozen(self.inertia))
        object.__setattr__(self, "action_high", _frozen(self.action_high))
        object.__setattr__(self, "gravity", _frozen(self.gravity))
        if self.inertia.shape != (3, 3) or self.action_high.shape != (NU,) or self.gravity.shape != (3,):
            raise ValueError(
                f"Plant: inertia must be 3x3, action_high ({NU},) and gravity (3,), got "
                f"{self.inertia.shape}, {self.action_high.shape}, {self.gravity.shape}"
            )

    @property
    def has_gravity(self) -> bool:
        return bool(np.any(self.gravity != 0.0))

    @property
    def hover_action(self) -> np.ndarray:
        """The action that holds the body at rest against gravity: ``[−m g, 0, 0]`` (7,) (zeros without gravity)."""
        u = np.zeros(NU)
        u[:3] = -self.mass * self.gravity
        return u

    @cached_property
    def inertia_inv(self) -> np.ndarray:
        """``J⁻¹`` (read-only), computed once."""
        return _frozen(np.linalg.inv(self.inertia))

    @property
    def action_low(self) -> np.ndarray:
        return -self.action_high

    @property
    def force_limit(self) -> float:
        return float(self.action_high[0])

    @property
    def torque_limit(self) -> float:
        return float(self.action_high[3])

    @property
    def theta_ddot_limit(self) -> float:
        return float(self.action_high[6])

    @property
    def theta0(self) -> float:
        return self.reference.theta0

    @property
    def thetaf(self) -> float:
        return self.reference.thetaf

    def __repr__(self) -> str:
        return (
            f"Plant(mass={self.mass:g}, inertia={self.inertia.tolist()}, dt={self.dt:g}, substeps={self.substeps}, "
            f"reference={self.reference.name!r}, timing_law={self.timing_law}, "
            f"gravity={self.gravity.tolist()}, action_delay={self.action_delay}, force_norm_limit={self.force_norm_limit}, "
            f"torque_norm_limit={self.torque_norm_limit})"
        )


def _moved_to_rules(name: str) -> property:
    def get(self):
        warnings.warn(
            f"Plant.{name} is a rule of the episode, not of the plant: read pf_gym.envs.rules_of(env).{name}",
            DeprecationWarning,
            stacklevel=2,
        )
        if self._rules is None:
            raise AttributeError(f"Plant.{name}: this plant was not built by an env; the episode's rules are the env's")
        return getattr(self._rules, name)

    get.__doc__ = f"Deprecated: ``pf_gym.envs.rules_of(env).{name}``."
    return property(get)


for _name in ("max_time", "theta_tolerance", "arrival_radius", "tube_radius"):
    setattr(Plant, _name, _moved_to_rules(_name))
del _name
