"""3-D rendering of ``PoseFollowing-v0`` with matplotlib (headless by default).

:class:`Renderer` draws into its own :class:`~matplotlib.figure.Figure` on a
:class:`~matplotlib.backends.backend_agg.FigureCanvasAgg` (the global
matplotlib backend is never touched), so ``rgb_array`` works on machines without
a display. The figure and its artists are created once and only updated per
frame. ``human`` mode additionally shows a pyplot window, when the current
pyplot backend is interactive; otherwise it warns once and draws nothing.

Drawn per frame: the reference path ``p_d(θ)`` with its moving frame
``(e1, e2, e3)`` (the columns of ``R(q_d)``, eq. 3) at a few fixed θ and, bold,
at the current θ; the body at ``p`` with its axes (columns of ``R(q)``); the
trail of past positions; the disturbance force (world frame) as an arrow when it
is non-zero; a title with ``t``, ``θ`` and ``θ̇``.
"""

from __future__ import annotations

import os
import sys

import numpy as np

from pf_gym.algebra import quat
from pf_gym.model.dynamics import THETA, THETA_DOT, P, Q

#: RGB colours of the e1, e2, e3 (x, y, z) axes
AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f77b4")
_NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}


def _display_available() -> bool:
    """Whether a pyplot window can be opened (a display exists and the backend is interactive)."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    import matplotlib

    backend = str(matplotlib.get_backend()).lower()
    return backend not in _NON_INTERACTIVE and "inline" not in backend


class Renderer:
    """Reusable 3-D view of one body following ``reference``.

    Parameters
    ----------
    reference : pf_gym.model.references.Reference
    human : bool
        Also show the frame in a pyplot window (if a display is available).
    fps : float
        Target frame rate of the window (``plt.pause(1/fps)``).
    size : (int, int)
        ``(width, height)`` of the returned frames in pixels.
    n_frames : int
        Number of fixed reference frames drawn along the path.
    """

    _warned_headless = False
    #: trails longer than this are thinned for drawing
    max_trail = 3000

    def __init__(self, reference, human: bool = False, fps: float = 30, size=(640, 480), n_frames: int = 6):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        self.reference = reference
        self.fps = float(fps)
        self.human = bool(human)
        self._window = None
        if self.human:
            if _display_available():
                import matplotlib.pyplot as plt

                self._plt = plt
            else:
                self.human = False
                if not Renderer._warned_headless:
                    from gymnasium import logger

                    logger.warn("render_mode='human': no display or interactive matplotlib backend; nothing is shown")
                    Renderer._warned_headless = True
        w, h = int(size[0]), int(size[1])
        dpi = 100
        self.fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((0.0, 0.0, 1.0, 0.93), projection="3d")
        self.ax = ax

        _, pts = reference.sample(400)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        extent = float(np.max(hi - lo))
        self.scale = 0.08 * extent  # length of the drawn frame axes
        margin = 2.0 * self.scale
        # flat references (e.g. the planar sine) get some depth, so the frames are visible
        grow = np.maximum(0.0, 0.3 * extent - (hi - lo)) / 2 + margin
        self._lo, self._hi = lo - grow, hi + grow
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], color="0.45", lw=1.2)
        # fixed reference frames along the path
        tf = np.linspace(reference.theta0, reference.thetaf, n_frames, endpoint=not reference.closed)
        R = reference.frame(tf)  # (n, 3, 3), columns e1 e2 e3
        P = reference.position(tf)
        segs, cols = [], []
        for k in range(3):
            for i in range(len(tf)):
                segs.append([P[i], P[i] + 0.8 * self.scale * R[i, :, k]])
                cols.append(AXIS_COLOURS[k])
        ax.add_collection3d(Line3DCollection(segs, colors=cols, linewidths=0.8, alpha=0.5))
        # moving artists
        z = np.zeros((2, 3))
        self._ref_axes = Line3DCollection([z] * 3, colors=AXIS_COLOURS, linewidths=1.5, linestyles="dashed")
        self._body_axes = Line3DCollection([z] * 3, colors=AXIS_COLOURS, linewidths=2.5)
        ax.add_collection3d(self._ref_axes)
        ax.add_collection3d(self._body_axes)
        (self._trail,) = ax.plot([], [], [], color="#9467bd", lw=1.0)
        (self._body,) = ax.plot([], [], [], "o", color="k", ms=5)
        (self._target,) = ax.plot([], [], [], "x", color="0.3", ms=6)
        (self._force,) = ax.plot([], [], [], color="#ff7f0e", lw=2.5)
        self._force_head = Line3DCollection([z] * 2, colors="#ff7f0e", linewidths=2.5)
        ax.add_collection3d(self._force_head)
        self._title = self.fig.text(0.5, 0.96, "", ha="center", va="center", fontsize=10, family="monospace")
        from matplotlib.ticker import MaxNLocator

        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(nbins=4))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.view_init(elev=25, azim=-60)
        # Blitting: the axes, the path and the fixed frames are drawn once into a
        # background that is restored each frame; only these artists are redrawn.
        self._collections = (self._ref_axes, self._body_axes, self._force_head)
        self._lines = (self._trail, self._force, self._target, self._body)
        for a in self._collections + self._lines + (self._title,):
            a.set_animated(True)
        self._background = None
        self._set_limits()

    def _set_limits(self) -> None:
        """Axis limits = the box ``[lo, hi]``; equal scale on the three axes."""
        ax = self.ax
        lo, hi = self._lo, self._hi
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(hi - lo, zoom=1.0)
        self._background = None

    def _keep_in_view(self, p) -> None:
        """Grow the view box if the body left it, so it stays visible."""
        if not np.all(np.isfinite(p)):
            return
        out = (p < self._lo) | (p > self._hi)
        if np.any(out):
            pad = 0.25 * float(np.max(self._hi - self._lo))
            self._lo = np.minimum(self._lo, p - pad)
            self._hi = np.maximum(self._hi, p + pad)
            self._set_limits()

    def draw(self, x, trail, disturbance, t) -> np.ndarray:
        """Draw state ``x`` (15,), ``trail`` (k, 3), ``disturbance`` ``[f_world, τ_body]`` at time ``t``.

        Returns the frame as an ``(H, W, 3)`` uint8 array (a new array each call).
        """
        x = np.asarray(x, dtype=np.float64)
        ref = self.reference
        p, q, theta, theta_dot = x[P], x[Q], float(x[THETA]), float(x[THETA_DOT])
        th = min(max(theta, ref.theta0), ref.thetaf)
        s = self.scale
        Rb = quat.to_matrix(q)
        Rd = ref.frame(th)
        pd = ref.position(th)
        self._body_axes.set_segments([np.array([p, p + s * Rb[:, k]]) for k in range(3)])
        self._ref_axes.set_segments([np.array([pd, pd + 0.8 * s * Rd[:, k]]) for k in range(3)])
        self._body.set_data_3d([p[0]], [p[1]], [p[2]])
        self._target.set_data_3d([pd[0]], [pd[1]], [pd[2]])
        tr = np.asarray(trail, dtype=np.float64).reshape(-1, 3)
        if len(tr) > self.max_trail:  # thin long trails (keeps the last point)
            tr = tr[(len(tr) - 1) % (len(tr) // self.max_trail + 1) :: len(tr) // self.max_trail + 1]
        self._trail.set_data_3d(tr[:, 0], tr[:, 1], tr[:, 2])
        f = np.asarray(disturbance, dtype=np.float64)[:3]
        fn = float(np.linalg.norm(f))
        if fn > 0.0 and np.isfinite(fn):
            # fixed drawn length (1.5 axis lengths); the magnitude is in the title
            d = f / fn
            tip = p + 1.5 * s * d
            self._force.set_data_3d([p[0], tip[0]], [p[1], tip[1]], [p[2], tip[2]])
            side = np.cross(d, (0.0, 0.0, 1.0) if abs(d[2]) < 0.9 else (1.0, 0.0, 0.0))
            side *= 0.2 * s / np.linalg.norm(side)
            back = tip - 0.35 * s * d
            self._force_head.set_segments([np.array([tip, back + side]), np.array([tip, back - side])])
            extra = f"  |f_dist|={fn:.3g} N"
        else:
            self._force.set_data_3d([], [], [])
            self._force_head.set_segments([])
            extra = ""
        self._title.set_text(f"t={float(t):7.3f} s   θ={theta:.4f}   dθ/dt={theta_dot:.4f}{extra}")
        self._keep_in_view(p)
        canvas = self.canvas
        if self._background is None:
            canvas.draw()  # full draw (animated artists skipped); sets the 3-D projection
            self._background = canvas.copy_from_bbox(self.fig.bbox)
        else:
            canvas.restore_region(self._background)
        renderer = canvas.get_renderer()
        for c in self._collections:
            c.do_3d_projection()
            c.draw(renderer)
        for a in self._lines:
            a.draw(renderer)
        self._title.draw(renderer)
        frame = np.asarray(self.canvas.buffer_rgba())[..., :3].copy()
        if self.human:
            self._show(frame)
        return frame

    def _show(self, frame) -> None:
        plt = self._plt
        if self._window is None or not plt.fignum_exists(self._window[0].number):
            fig = plt.figure("pf_gym/PoseFollowing-v0", figsize=self.fig.get_size_inches())
            ax = fig.add_axes((0, 0, 1, 1))
            ax.set_axis_off()
            self._window = (fig, ax.imshow(frame))
            plt.show(block=False)
        else:
            self._window[1].set_data(frame)
        plt.pause(1.0 / self.fps)

    def close(self) -> None:
        """Close the window (if any) and release the figure; safe to call twice."""
        if self._window is not None:
            self._plt.close(self._window[0])
            self._window = None
        if self.fig is not None:
            self.fig.clear()
            self.fig = None


class Trail:
    """The positions drawn as the body's trail: a growing buffer; :meth:`due` says when human mode redraws."""

    def __init__(self, every: int = 1):
        self.every = int(every)
        self._buf = np.zeros((1024, 3))
        self._n = 0

    def clear(self) -> None:
        self._n = 0

    def push(self, p) -> None:
        if self._n == len(self._buf):
            self._buf = np.concatenate([self._buf, np.zeros_like(self._buf)])
        self._buf[self._n] = p
        self._n += 1

    def due(self) -> bool:
        """Every ``every``-th point (the first included)."""
        return (self._n - 1) % self.every == 0

    @property
    def points(self) -> np.ndarray:
        return self._buf[: self._n]
