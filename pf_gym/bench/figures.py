"""Figures of a run (matplotlib, PNG): analogs of the paper's Fig. 1 (study 2) and Fig. 2 (study 1).

Drawn on ``matplotlib.figure.Figure`` with the Agg canvas, so no GUI backend
is touched. Each function takes a :class:`~pf_gym.bench.runner.RunResult` and
an output directory and returns the paths it wrote.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pf_gym.algebra import quat
from pf_gym.bench.claims import settings
from pf_gym.bench.scenarios import cached_reference
from pf_gym.model import disturbances as dist
from pf_gym.model.dynamics import P, Q

COLORS = (
    "tab:blue",
    "tab:orange",
    "tab:green",
    "tab:red",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:gray",
    "tab:olive",
    "tab:cyan",
)


def _figure(w, h):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    import io as _io

    from pf_gym.bench.io import atomic_write_bytes

    buf = _io.BytesIO()
    fig.savefig(buf, format="png")
    return atomic_write_bytes(path, buf.getvalue())


def _episodes(result, variant):
    return [
        (r, result.trajectories[r["index"]]) for r in result.rows if r["variant"] == variant and r["index"] in result.trajectories
    ]


def _reference(result):
    return cached_reference(result.scenario.env.get("reference", "spatial"))


def theta_windows(scenario) -> list[tuple[float, float]]:
    """θ windows of the scenario's pulses (the disturbance windows drawn on the figures)."""
    out = []
    for s in dist.parse_all(scenario.env.get("disturbances", ())):
        if isinstance(s, dist.WrenchPulse) and s.theta_window is not None:
            out.append(tuple(s.theta_window))
    return out


#: body-axis triads of Fig. 1a per motion, drawn during the approach only (before this fraction of t_conv)
TRIADS, TRIAD_SPAN, TRIAD_LENGTH = 3, 0.6, 0.2


def triad_times(t, t_conv, n: int = TRIADS, span: float = TRIAD_SPAN) -> np.ndarray:
    """Indices into ``t`` of the ``n`` body-axis triads of a motion: evenly spread over ``[0, span · t_conv]``.

    Kept out of the convergence region, where every motion ends on the same
    stretch of the path and the triads would pile up.
    """
    t = np.asarray(t)
    k = max(int(np.searchsorted(t, span * t_conv, side="right")) - 1, 0)
    return np.unique(np.linspace(0, k, n).round().astype(int))


def _frames3d(ax, tr, idx, length=TRIAD_LENGTH):
    """Body-axis triads (x red, y green, z blue) at the recorded instants ``idx``."""
    p, q = tr["state"][idx, P], tr["state"][idx, Q]
    for k, c in enumerate(("r", "g", "b")):
        e = np.zeros(3)
        e[k] = length
        d = quat.rotate(q, e)
        ax.quiver(p[:, 0], p[:, 1], p[:, 2], d[:, 0], d[:, 1], d[:, 2], color=c, linewidth=0.8, arrow_length_ratio=0.0)


def _ref3d(ax, ref):
    _, pr = ref.sample(600)
    ax.plot(pr[:, 0], pr[:, 1], pr[:, 2], color="k", lw=1.2, label="reference", zorder=5)
    ax.tick_params(labelsize=8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def motions_plot(result, profiles):
    """Fig. 1a: the motions from every start per profile, until θ_conv + 1 s, with a few body-axis triads."""
    sc = result.scenario
    ref = _reference(result)
    labels = {v.name: v.display for v in sc.variants}
    starts = [st.name for st in sc.starts]
    fig = _figure(6.0 * len(profiles), 6.2)
    for j, p in enumerate(profiles):
        ax = fig.add_subplot(1, len(profiles), j + 1, projection="3d")
        _ref3d(ax, ref)
        for r, tr in _episodes(result, p):
            c = COLORS[starts.index(r["start"]) % len(COLORS)]
            t_end = (r["time_converged"] or tr["t"][-1]) + 1.0
            sel = tr["t"] <= t_end
            xyz = tr["state"][sel, :3]
            ax.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], color=c, lw=1.6, label=f"start {r['start']}")
            ax.scatter(*xyz[0], color=c, s=25)
            _frames3d(ax, tr, triad_times(tr["t"], r["time_converged"] or 8.0))
        ax.set_title(labels.get(p, p), fontsize=10)
        ax.view_init(elev=22, azim=-60)
        if j == 0:
            ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(
        "Motions from each start until they reach the path (θ_conv + 1 s); body axes x/y/z in red/green/blue on the approach",
        fontsize=11,
    )
    return fig


def stability_figures(result, out_dir) -> list[Path]:
    """Fig. 1 analogs: 3D motions per profile, θ̇ against θ_vd, and the λ-switch ablation."""
    out_dir = Path(out_dir)
    sc = result.scenario
    s = settings("stability", sc.claims)
    ref = _reference(result)
    labels = {v.name: v.display for v in sc.variants}
    starts = [st.name for st in sc.starts]
    paths = []
    profiles = [p for p in s["profiles"] if _episodes(result, p)]
    # (a) motions from every start, per profile
    if profiles:
        paths.append(_save(motions_plot(result, profiles), out_dir / "fig1a_motions.png"))
        # (b) θ̇ against the profile
        fig = _figure(5.0 * len(profiles), 4.0)
        axes = fig.subplots(1, len(profiles), sharey=True, squeeze=False)[0]
        for ax, p in zip(axes, profiles):
            eps = _episodes(result, p)
            for r, tr in eps:
                c = COLORS[starts.index(r["start"]) % len(COLORS)]
                ax.plot(tr["theta"], tr["theta_dot"], color=c, lw=1.3, label=f"θ̇, start {r['start']}")
            th = np.linspace(ref.theta0, ref.thetaf, 400)
            if eps and np.isfinite(eps[0][1]["theta_vd"]).any():
                from pf_gym.bench.controllers import resolve

                ctrl = resolve(sc.variant(p).controller, sc.make_env(sc.variant(p)), **sc.variant(p).params)
                ax.plot(th, ctrl.profile.value(th), "k--", lw=1.5, label="θ_vd(θ)")
            ax.set_title(labels.get(p, p), fontsize=10)
            ax.set_xlabel("θ")
            ax.grid(alpha=0.3)
        axes[0].set_ylabel("θ̇ [1/s]")
        axes[0].legend(fontsize=8, loc="lower right")
        fig.suptitle("θ̇ converges to the assigned profile θ_vd (Theorem 2)", fontsize=11)
        paths.append(_save(fig, out_dir / "fig1b_theta_dot.png"))
    # (c) λ-switch ablation
    abl = _episodes(result, s["ablation"])
    refr = {r["start"]: (r, tr) for r, tr in _episodes(result, s["ablation_reference"])}
    if abl and abl[0][0]["start"] in refr:
        (ra, ta), (rr, trr) = abl[0], refr[abl[0][0]["start"]]
        fig = _figure(13, 6.2)
        gs = fig.add_gridspec(3, 2, width_ratios=(1.25, 1))
        ax = fig.add_subplot(gs[:, 0], projection="3d")
        _ref3d(ax, ref)
        for tr, c, lab in (
            (trr, "tab:blue", f"{labels.get(rr['variant'])} (λ switch)"),
            (ta, "tab:red", labels.get(ra["variant"])),
        ):
            xyz = tr["state"][:, P]
            ax.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], color=c, lw=1.5, label=lab)
            _frames3d(ax, tr, triad_times(tr["t"], 8.0, n=9, span=1.0), length=0.35)
        ax.scatter(*ta["state"][0, :3], color="k", s=30)
        ax.set_title(f"start {ra['start']}: q_e,w(0) = {rr['start_qe_scalar']:+.2f}", fontsize=10)
        ax.legend(loc="upper left", fontsize=8)
        ax.view_init(elev=22, azim=-60)
        rows = (("position_error", "‖p_e‖ [m]", True), ("attitude_error", "φ_e [rad]", True), ("qe_w", "q_e,w", False))
        for k, (key, lab, log) in enumerate(rows):
            a = fig.add_subplot(gs[k, 1])
            for tr, c, name in ((trr, "tab:blue", "with λ switch"), (ta, "tab:red", "λ ≡ +1")):
                y = tr["qe"][:, 0] if key == "qe_w" else tr[key]
                (a.semilogy if log else a.plot)(tr["t"], np.maximum(y, 1e-7) if log else y, color=c, lw=1.3, label=name)
            if k == 0:
                a.legend(fontsize=8)
            a.set_ylabel(lab)
            a.grid(alpha=0.3)
            if key == "qe_w":
                a.axhline(1, color="k", lw=0.6, ls=":")
                a.axhline(-1, color="k", lw=0.6, ls=":")
                a.set_xlabel("t [s]")
        fig.suptitle("λ-switch ablation: λ ≡ +1 unwinds the long way to +Î", fontsize=11)
        paths.append(_save(fig, out_dir / "fig1c_lambda_ablation.png"))
    return paths


def comparison_figure(result, out_dir, name: str = "fig2_tracking_vs_following.png", quaternions: bool = True) -> list[Path]:
    """Fig. 2 analog (or a generic comparison) saved as ``out_dir/name`` (:func:`comparison_plot`)."""
    fig = comparison_plot(result, quaternions)
    return [] if fig is None else [_save(fig, Path(out_dir) / name)]


def comparison_plot(result, quaternions: bool = True):
    """Fig. 2 analog: top view, θ̇(t), d⊥ and q (or ‖p_e‖) against arc length; every mark in a legend. ``None`` without data."""
    from matplotlib.patches import Patch

    sc = result.scenario
    ref = _reference(result)
    labels = {v.name: v.display for v in sc.variants}
    wins = theta_windows(sc)
    variants = [v.name for v in sc.variants if _episodes(result, v.name)]
    if not variants:
        return None
    fig = _figure(13, 10.5)
    gs = fig.add_gridspec(3, 2, height_ratios=(1.1, 1, 1))
    top = fig.add_subplot(gs[0, :])
    _, pr = ref.sample(800)
    top.plot(pr[:, 0], pr[:, 1], "k-", lw=2.5, alpha=0.35, label="reference")
    for lo, hi in wins:
        pw = ref.position(np.linspace(lo, hi, 50))
        top.plot(
            pw[:, 0],
            pw[:, 1],
            color="gold",
            lw=7,
            alpha=0.8,
            solid_capstyle="butt",
            label=f"disturbance window θ ∈ ({lo:g}, {hi:g})",
        )
    a_th, a_d = fig.add_subplot(gs[1, 0]), fig.add_subplot(gs[1, 1])
    a_q1, a_q2 = fig.add_subplot(gs[2, 0]), fig.add_subplot(gs[2, 1])
    qmax_xy = 0.0
    for j, v in enumerate(variants):
        c = COLORS[j % len(COLORS)]
        for k, (_, tr) in enumerate(_episodes(result, v)):
            lab = labels.get(v, v) if k == 0 else None
            xyz = tr["state"][:, P]
            th = np.clip(tr["theta"], ref.theta0, ref.thetaf)
            s = ref.arc_length(th)
            top.plot(xyz[:, 0], xyz[:, 1], color=c, lw=1.3, label=lab)
            a_th.plot(tr["t"], tr["theta_dot"], color=c, lw=1.3, label=lab)
            a_d.plot(s, tr["transverse_distance"], color=c, lw=1.3, label=lab)
            for lo, hi in wins:
                inw = (tr["theta"] > lo) & (tr["theta"] < hi)
                if inw.any():
                    a_th.axvspan(tr["t"][inw][0], tr["t"][inw][-1], color=c, alpha=0.08)
            if quaternions:
                q = tr["state"][:, Q]
                a_q1.plot(s, q[:, 0], color=c, lw=1.3, label=lab)
                a_q2.plot(s, q[:, 3], color=c, lw=1.3, label=lab)
                qmax_xy = max(qmax_xy, float(np.abs(q[:, 1:3]).max()))
            else:
                a_q1.semilogy(tr["t"], np.maximum(tr["position_error"], 1e-7), color=c, lw=1.3, label=lab)
                a_q2.semilogy(tr["t"], np.maximum(tr["attitude_error"], 1e-7), color=c, lw=1.3, label=lab)
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_title("top view of every controller's path", fontsize=10)
    top.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    top.grid(alpha=0.3)
    a_th.set_xlabel("t [s]")
    a_th.set_ylabel("θ̇ [1/s]")
    a_th.set_title("θ̇(t)" + (" (shaded: inside the disturbance window)" if wins else ""), fontsize=10)
    a_d.set_xlabel("arc length s(θ) [m]")
    a_d.set_ylabel("d⊥ [m]")
    a_d.set_title("transverse distance against arc length", fontsize=10)
    sw = [(float(ref.arc_length(lo)), float(ref.arc_length(hi))) for lo, hi in wins]
    panels = (a_d, a_q1, a_q2) if quaternions else (a_d,)
    for a in panels:
        for k, (lo, hi) in enumerate(sw):
            a.axvspan(lo, hi, color="gold", alpha=0.3, label="disturbance window" if k == 0 else None)
    if quaternions:
        sr = ref.arc_length(np.linspace(ref.theta0, ref.thetaf, 600))
        qr = ref.attitude(np.linspace(ref.theta0, ref.thetaf, 600))
        a_q1.plot(sr, qr[:, 0], "k--", lw=1, label="reference")
        a_q2.plot(sr, qr[:, 3], "k--", lw=1, label="reference")
        a_q1.set_ylabel("q_w")
        a_q2.set_ylabel("q_z")
        a_q1.set_title(f"attitude quaternion against arc length (max |q_x|, |q_y| = {qmax_xy:.1g})", fontsize=10)
        a_q2.set_title("attitude quaternion against arc length", fontsize=10)
        for a in (a_q1, a_q2):
            a.set_xlabel("arc length s(θ) [m]")
    else:
        a_q1.set_ylabel("‖p_e‖ [m]")
        a_q2.set_ylabel("φ_e [rad]")
        for a in (a_q1, a_q2):
            a.set_xlabel("t [s]")
    for a in (a_th, a_d, a_q1, a_q2):
        a.grid(alpha=0.3)
    handles, _ = a_th.get_legend_handles_labels()
    if wins:
        handles.append(Patch(color="0.5", alpha=0.25, label="inside the disturbance window"))
    a_th.legend(handles=handles, fontsize=7, loc="center right")
    for a in panels:  # the variants' colours are in the θ̇ panel's legend
        keep = [(h, lab) for h, lab in zip(*a.get_legend_handles_labels()) if lab in ("reference", "disturbance window")]
        if keep:
            a.legend(*zip(*keep), fontsize=7)
    fig.suptitle(
        f"{sc.name}: " + ("pose-tracking vs pose-following under the disturbance" if quaternions else "comparison"), fontsize=11
    )
    return fig


def make_figures(result, out_dir) -> list[Path]:
    """The figures of the scenario's kind (``generic``: the comparison figure)."""
    kind = result.scenario.kind
    fig_dir = Path(out_dir) / "figures"
    if kind == "stability":
        return stability_figures(result, fig_dir)
    if kind == "tracking-vs-following":
        return comparison_figure(result, fig_dir)
    return comparison_figure(result, fig_dir, name="comparison.png", quaternions=False)
