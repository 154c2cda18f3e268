"""What an episode of ``PoseFollowing-v0`` asks, apart from the plant.

The env publishes two values, as dm_control separates its ``Physics`` from its
``Task``:

* ``env.unwrapped.plant`` -- what the body *is*
  (:class:`~pf_gym.model.plant.Plant`: mass, inertia, control period and
  substeps, actuator limits, gravity, delay, the reference and the timing law);
* ``env.unwrapped.rules`` -- what an episode *asks*
  (:class:`EpisodeRules`: the time limit, when θ counts as at its end, what
  counts as arriving or leaving the tube, the divergence bounds that end an
  episode as a failure, and what the reward weighs).

Both are nominal and fixed for the env's lifetime; :func:`pf_gym.envs.rules_of`
finds the rules through wrappers and vector envs, as
:func:`pf_gym.envs.plant_of` finds the plant. A controller that plans against
the episode's rules (an MPC's tube constraint, a time-optimal bound's end
point) reads them there; every controller reads the same values.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType

#: the default ``arrival_radius`` (m): reaching θf farther than this from ``p_d(θ)`` is a failure ("finished off
#: the path"), so a policy cannot race θ to the end and leave the body behind. Every episode of the paper's
#: studies arrives within 1e-3 m, so their outcomes are unchanged; ``arrival_radius=None`` (or ``False``, as a
#: TOML scenario file writes it: ``arrival_radius = false``) turns the check off.
DEFAULT_ARRIVAL_RADIUS = 1.0
#: the reward's default weights (the env docstring's reward table)
DEFAULT_REWARD_WEIGHTS = {"progress": 1.0, "position": 1.0, "attitude": 0.5, "effort": 0.01}


@dataclass(frozen=True, eq=False)
class EpisodeRules:
    """The rules of an episode of ``PoseFollowing-v0`` (module docstring); built by the env from its keywords.

    Attributes
    ----------
    max_time : float
        Time limit (s): the episode is truncated after ``⌈max_time / dt⌉`` periods.
    theta_tolerance : float
        θ is at its end once ``θ ≥ θf − theta_tolerance`` (:meth:`theta_end`).
    arrival_radius : float or None
        Reaching the end of θ counts as arriving only within this Cartesian error (m); farther away it
        ends the episode as a failure ("finished off the path"). Default :data:`DEFAULT_ARRIVAL_RADIUS`;
        ``None``: reaching the end of θ is arriving.
    tube_radius : float or None
        A contour error (distance to the path) above it ends the episode as a failure (m).
    max_position_error, max_speed, max_angular_speed : float
        Divergence bounds (m, m/s, rad/s): beyond any of them the episode ends as a failure.
    reward_weights : Mapping[str, float]
        Weights of the reward's ``progress``, ``position``, ``attitude`` and ``effort`` terms (read-only).
    pace : str, float or None
        The task's progress pace ``θ_vd``: a profile preset name or a positive number (1/s); ``None``: not
        set. It changes nothing in the plant or in how the episode is judged: it is the setting every
        controller may read alike (the built-in laws run at it when given no ``profile``).
    """

    max_time: float = 120.0
    theta_tolerance: float = 1e-3
    arrival_radius: float | None = DEFAULT_ARRIVAL_RADIUS
    tube_radius: float | None = None
    max_position_error: float = 1e3
    max_speed: float = 1e3
    max_angular_speed: float = 1e4
    reward_weights: Mapping = field(default_factory=lambda: dict(DEFAULT_REWARD_WEIGHTS))
    pace: object = None

    def __post_init__(self):
        object.__setattr__(self, "reward_weights", MappingProxyType(dict(self.reward_weights)))

    def __reduce__(self):  # a mapping proxy does not pickle: rebuild from the plain values (envs pickle, vector workers)
        values = (getattr(self, f.name) for f in fields(self))
        return (type(self), tuple(dict(v) if isinstance(v, MappingProxyType) else v for v in values))

    def theta_end(self, reference) -> float:
        """Where θ's end is judged on ``reference``: ``θf − theta_tolerance``."""
        return float(reference.thetaf) - self.theta_tolerance

    def __repr__(self) -> str:
        return (
            f"EpisodeRules(max_time={self.max_time:g}, theta_tolerance={self.theta_tolerance:g}, "
            f"arrival_radius={self.arrival_radius}, tube_radius={self.tube_radius}, "
            f"max_position_error={self.max_position_error:g}, max_speed={self.max_speed:g}, "
            f"max_angular_speed={self.max_angular_speed:g}, reward_weights={dict(self.reward_weights)}, pace={self.pace!r})"
        )
