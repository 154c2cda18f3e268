"""Geometric references Γ (eq. 3): paths with moving frames, and the built-ins of the paper.

>>> ref = make_reference("sine")          # study 1: planar sine + planar frame
>>> ref = make_reference("spatial")       # study 2: closed spline + rotation-minimising frame
>>> ref.dq(0.3), ref.twist(0.3), ref.d_twist(0.3)    # eqs. 13a, 13b, 14b

See :class:`Reference` for the conventions (world frame, derivatives per unit θ).
"""

from __future__ import annotations

import inspect

from pf_gym.model.references.base import Frame, Path, Reference
from pf_gym.model.references.curves import CallablePath, Helix, Line, SinePath, WaypointSpline
from pf_gym.model.references.frames import AttitudeFunction, PlanarFrame, RotationMinimizingFrame
from pf_gym.model.references.tracks import ClimbPath, CurvatureTrack, FigureEight

__all__ = [
    "Reference",
    "Path",
    "Frame",
    "SinePath",
    "WaypointSpline",
    "Helix",
    "Line",
    "CallablePath",
    "CurvatureTrack",
    "FigureEight",
    "ClimbPath",
    "PlanarFrame",
    "RotationMinimizingFrame",
    "AttitudeFunction",
    "make_reference",
    "REFERENCES",
    "SPATIAL_WAYPOINTS",
]

#: Waypoints (x, y, z) [m] of the closed spatial curve of study 2 (the authors' parameters).
SPATIAL_WAYPOINTS = (
    (0.0, -3.0, 2.0),
    (1.0, -2.0, 2.0),
    (0.0, 0.0, 3.0),
    (1.0, 1.0, 5.0),
    (0.0, 1.0, 7.0),
    (-1.0, 1.0, 5.0),
    (0.0, 0.0, 3.0),
    (-1.0, -2.0, 2.0),
    (0.0, -3.0, 2.0),
)


def _sine(*, length_x=6.0, amplitude=0.5, frequency=15.0):
    """Study 1: ``[6θ, 0.5 sin 15θ, 0]`` with e3 = world z, e2 = e3 × e1."""
    return Reference(SinePath(length_x, amplitude, frequency), PlanarFrame((0.0, 0.0, 1.0)), name="sine")


def _spatial(*, points=SPATIAL_WAYPOINTS, up=(0.0, 0.0, 1.0), n_steps=20000):
    """Study 2: periodic C² cubic spline (chord-length θ ∈ [0, 1]) + rotation-minimising frame.

    The authors used the Euler–Rodrigues frame of a Pythagorean-hodograph
    approximation; the RMF is the closest standard choice (the authors' parameters).
    """
    return Reference(WaypointSpline(points, closed=True), RotationMinimizingFrame(up, n_steps), name="spatial")


def _helix(*, radius=1.0, pitch=0.5, turns=2.0, center=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0), n_steps=20000):
    """Helix about world z + rotation-minimising frame."""
    return Reference(Helix(radius, pitch, turns, center), RotationMinimizingFrame(up, n_steps), name="helix")


def _line(*, start=(0.0, 0.0, 0.0), end=(1.0, 0.0, 0.0), up=(0.0, 0.0, 1.0)):
    """Straight line + (constant) rotation-minimising frame."""
    return Reference(Line(start, end), RotationMinimizingFrame(up, 64), name="line")


def _track(*, ramp=0.3, climb=1.5, up=(0.0, 0.0, 1.0), n_steps=20000):
    """Closed track (:class:`CurvatureTrack`): straights, a tight (0.6 m) and a wide (2 m) 90° turn per half,
    a 1.5 m climb and descent; about 24.2 m; rotation-minimising frame."""
    return Reference(CurvatureTrack(ramp=ramp, climb=climb), RotationMinimizingFrame(up, n_steps), name="track")


def _figure8(*, a=2.5, b=2.0, h=0.5, center=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0), n_steps=20000):
    """3-D figure-eight (:class:`FigureEight`) + rotation-minimising frame."""
    return Reference(FigureEight(a, b, h, center), RotationMinimizingFrame(up, n_steps), name="figure8")


def _climb(*, length=6.0, height=3.0, weave=1.0, up=(0.0, 0.0, 1.0), n_steps=20000):
    """Climbing path (:class:`ClimbPath`): 3 m up over 6 m, weaving ±1 m; rotation-minimising frame."""
    return Reference(ClimbPath(length, height, weave), RotationMinimizingFrame(up, n_steps), name="climb")


#: name → factory (keyword-only arguments) of the built-in references.
REFERENCES = {
    "sine": _sine,
    "spatial": _spatial,
    "helix": _helix,
    "line": _line,
    "track": _track,
    "figure8": _figure8,
    "climb": _climb,
}


def make_reference(name: str, **kwargs) -> Reference:
    """Built-in reference by name (``"sine"``, ``"spatial"``, ``"helix"``, ``"line"``, ``"track"``, ``"figure8"``, ``"climb"``).

    ``kwargs`` go to the factory in :data:`REFERENCES`; unknown names raise
    ``ValueError`` listing the valid ones, unknown keyword arguments ``TypeError``
    naming them and listing the accepted ones.
    """
    if name not in REFERENCES:
        raise ValueError(f"unknown reference name {name!r}; valid names: {sorted(REFERENCES)}")
    factory = REFERENCES[name]
    params = inspect.signature(factory).parameters
    unknown = sorted(set(kwargs) - set(params))
    if unknown:
        raise TypeError(f"make_reference({name!r}): unknown keyword argument(s) {unknown}; accepted: {list(params)}")
    return factory(**kwargs)
