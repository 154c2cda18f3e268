"""Accuracy of the dense reference table (:class:`pf_gym.model.references.table.ReferenceTable`).

The table is compared channel by channel with the references' exact methods at
random θ. Errors are measured relative to each channel's scale (its largest
absolute value over the domain):

* smooth references ("sine", "helix", "line"): ≤ ``SMOOTH_REL`` = 1e-9 everywhere
  with the default 4097 nodes, and the error falls as ``h⁴`` when the nodes double;
* "spatial" (a C² cubic spline, so ``p‴`` and the frame's ``ω_d′`` jump at the
  knots): ≤ ``SPLINE_FAR_REL`` = 1e-8 outside the grid intervals that contain a
  knot -- for the ``ω_d′`` channel outside ``KNOT_MARGIN`` = 3 intervals, since its
  stored derivative comes from a 5-point grid stencil that sees a knot from two
  nodes away. In the interval containing a knot, a channel whose k-th
  θ-derivative jumps by Δ has error ≤ ``KNOT_FACTOR · h^k · Δ`` = ``h^k Δ / 4``
  (what piecewise-linear interpolation of a kink gives; measured ≤ 0.15 h^k Δ):
  ``p″`` and ``ω_d`` (k = 1), ``p′`` and ``q_d`` (k = 2), ``p`` and ``s`` (k = 3);
  ``ω_d′`` itself jumps (k = 0) and is off by up to the jump there.
"""

from __future__ import annotations

import numpy as np
import pytest

from pf_gym.model.references import make_reference
from pf_gym.model.references import table as T
from pf_gym.model.references.closest import closest
from pf_gym.model.references.table import DEFAULT_NODES, ReferenceTable

SMOOTH_REL = 1e-9
SPLINE_FAR_REL = 1e-8
KNOT_MARGIN = 3
KNOT_FACTOR = 0.25
#: channel name → (slice of the table layout, exact method name)
CHANNELS = {
    "p": (slice(T.P, T.P + 3), "position"),
    "dp": (slice(T.DP, T.DP + 3), "d_position"),
    "ddp": (slice(T.DDP, T.DDP + 3), "dd_position"),
    "q": (slice(T.Q, T.Q + 4), "attitude"),
    "w": (slice(T.W, T.W + 3), "omega"),
    "dw": (slice(T.DW, T.DW + 3), "d_omega"),
    "s": (slice(T.S, T.S + 1), "arc_length"),
}
_REFS: dict = {}


def ref_of(name):
    if name not in _REFS:
        _REFS[name] = make_reference(name)
    return _REFS[name]


def exact(ref, name, theta):
    v = np.asarray(getattr(ref, CHANNELS[name][1])(theta), dtype=np.float64)
    return v[..., None] if name == "s" else v


def channel_scale(ref, name):
    grid = np.linspace(ref.theta0, ref.thetaf, 20001)
    return float(np.abs(exact(ref, name, grid)).max())


def channel_errors(ref, tab, theta):
    ev = tab.evaluate(theta)
    return {c: np.abs(ev[..., s] - exact(ref, c, theta)).max(axis=-1) for c, (s, _) in CHANNELS.items()}


@pytest.mark.parametrize("name", ["sine", "helix", "line"])
def test_smooth_references_interpolated_to_documented_bound(name):
    ref = ref_of(name)
    tab = ref.table()
    assert tab.nodes == DEFAULT_NODES
    theta = np.random.default_rng(0).uniform(ref.theta0, ref.thetaf, 20000)
    errs = channel_errors(ref, tab, theta)
    for c, e in errs.items():
        bound = SMOOTH_REL * channel_scale(ref, c) + 1e-14
        assert e.max() <= bound, f"{name}/{c}: max error {e.max():.3g} > {bound:.3g}"


def _knot_jump(ref, method, knots, eps=1e-9):
    f = getattr(ref, method)
    return float(np.abs(f(knots + eps) - f(knots - eps)).max())


def test_spatial_spline_interpolation_away_from_and_at_knots():
    ref = ref_of("spatial")
    tab = ref.table()
    h = tab.h
    knots = np.asarray(ref.path.breakpoints)[1:-1]
    assert knots.size > 0
    rng = np.random.default_rng(1)
    theta = np.concatenate(
        [rng.uniform(ref.theta0, ref.thetaf, 20000), (knots[:, None] + rng.uniform(-2, 2, (1, 400)) * h).ravel()]
    )
    theta = np.clip(theta, ref.theta0, ref.thetaf)
    dist = np.min(np.abs(theta[:, None] - knots[None, :]), axis=1) / h
    near = dist <= 1.0
    errs = channel_errors(ref, tab, theta)

    for c, e in errs.items():
        far = dist > (KNOT_MARGIN if c == "dw" else 1.0)
        bound = SPLINE_FAR_REL * channel_scale(ref, c)
        assert e[far].max() <= bound, f"spatial/{c} away from knots: {e[far].max():.3g} > {bound:.3g}"

    jump_p3 = _knot_jump(ref, "ddd_position", knots)  # p‴ jumps
    jump_dw = _knot_jump(ref, "d_omega", knots)  # ω_d′ jumps
    assert jump_p3 > 1.0 and jump_dw > 1.0  # the knots are genuine (else this test proves nothing)
    near_bounds = {
        "p": h**3 * jump_p3,
        "dp": h**2 * jump_p3,
        "ddp": h * jump_p3,
        "q": h**2 * jump_dw,
        "w": h * jump_dw,
        "s": h**3 * jump_p3,
    }
    for c, b in near_bounds.items():
        assert errs[c][near].max() <= KNOT_FACTOR * b, (
            f"spatial/{c} near knots: {errs[c][near].max():.3g} > {KNOT_FACTOR * b:.3g}"
        )
    assert errs["dw"][near].max() <= 1.5 * jump_dw
    # the continuous channels are still accurate in absolute terms near a knot
    assert errs["p"][near].max() < 1e-8 and errs["q"][near].max() < 1e-6


@pytest.mark.parametrize("name,nodes", [("sine", (513, 1025, 2049)), ("helix", (257, 513, 1025))])
def test_error_falls_as_h4(name, nodes):
    ref = ref_of(name)
    theta = np.random.default_rng(2).uniform(ref.theta0, ref.thetaf, 4000)
    per_n = [channel_errors(ref, ReferenceTable.from_reference(ref, n), theta) for n in nodes]
    for c in CHANNELS:
        e = np.array([d[c].max() for d in per_n])
        if e[0] < 1e-13:  # interpolated exactly (e.g. the helix's linear arc length)
            continue
        orders = np.log2(e[:-1] / e[1:])
        assert np.all((orders >= 3.5) & (orders <= 4.5)), f"{name}/{c}: errors {e}, orders {orders}"


@pytest.mark.parametrize("name", ["sine", "spatial"])
def test_theta_outside_domain_is_clamped(name):
    ref = ref_of(name)
    tab = ref.table()
    lo, hi = tab.evaluate(ref.theta0), tab.evaluate(ref.thetaf)
    np.testing.assert_array_equal(tab.evaluate([ref.theta0 - 0.5, ref.theta0 - 1e-3]), np.stack([lo, lo]))
    np.testing.assert_array_equal(tab.evaluate([ref.thetaf + 1e-3, ref.thetaf + 7.0]), np.stack([hi, hi]))
    for c in ("p", "q", "dp"):
        s = CHANNELS[c][0]
        np.testing.assert_allclose(lo[s], exact(ref, c, ref.theta0), rtol=0, atol=1e-12)
        np.testing.assert_allclose(hi[s], exact(ref, c, ref.thetaf), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["sine", "spatial", "helix", "line"])
def test_attitude_channel_has_unit_norm(name):
    ref = ref_of(name)
    tab = ReferenceTable.from_reference(ref, 513, check=False)  # coarse: the raw interpolant would be off the sphere
    theta = np.random.default_rng(3).uniform(ref.theta0, ref.thetaf, 5000)
    q = tab.evaluate(theta)[:, T.Q : T.Q + 4]
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, rtol=0, atol=4e-16)


def test_evaluate_shapes_and_node_count_validation():
    tab = ref_of("sine").table()
    assert tab.evaluate(0.3).shape == (T.NCH,)
    assert tab.evaluate(np.full((3, 4), 0.3)).shape == (3, 4, T.NCH)
    np.testing.assert_array_equal(tab.evaluate(np.full((3, 4), 0.3))[2, 1], tab.evaluate(0.3))
    with pytest.raises(ValueError, match="nodes"):
        ReferenceTable.from_reference(ref_of("sine"), 5)
    assert ref_of("sine").table() is ref_of("sine").table()  # cached per node count


@pytest.mark.parametrize("name", ["sine", "helix", "spatial"])
def test_closest_point_agrees_with_the_reference_projection(name):
    """The compiled closest-point search on the table equals Reference.project (polyline search + Newton on the
    exact path, an independent implementation) within the window, to the table's interpolation error."""
    ref = make_reference(name)
    tab = ref.table()
    rng = np.random.default_rng(7)
    th0 = rng.uniform(0.05, 0.95, 500)
    pts = ref.position(th0) + rng.normal(scale=0.2, size=(500, 3))
    th_t, d_t = closest(tab, pts, th0, 0.1)
    th_r, d_r = ref.project(pts, theta_guess=th0, window=0.1)
    tol = 1e-12 if name != "spatial" else 1e-9  # the spline's knots: the table is the interpolant there
    np.testing.assert_allclose(d_t, d_r, atol=tol)
    assert np.all(np.abs(th_t - th0) <= 0.1 + 1e-15)
    # the distance is the one to the point found, and no sample of the window is closer
    np.testing.assert_allclose(d_t, np.linalg.norm(pts - tab.evaluate(th_t)[:, T.P : T.P + 3], axis=-1), atol=1e-12)
    grid = np.clip(th0[:, None] + np.linspace(-0.1, 0.1, 401), ref.theta0, ref.thetaf)
    dense = np.linalg.norm(pts[:, None, :] - tab.evaluate(grid)[..., T.P : T.P + 3], axis=-1).min(axis=1)
    assert np.all(d_t <= dense + 1e-12)


def test_table_resolution_is_checked_when_built(monkeypatch):
    """A reference too detailed for the default grid gets more nodes; one too detailed for an explicit node count
    (or for the largest table) is refused, naming the node count that would do."""
    from pf_gym.envs import PoseFollowingEnv

    ref = make_reference("helix", turns=2000)  # 2 nodes per turn at the default 4097 nodes
    tab = ref.table()
    assert tab.nodes > DEFAULT_NODES
    th = np.linspace(0.0, 1.0, 20001)
    off = np.linalg.norm(tab.evaluate(th)[:, T.P : T.P + 3] - ref.position(th), axis=1).max()
    assert off < 1e-3  # a body exactly on the path reads (almost) no error; the 4097-node table is off by 0.2 m
    with pytest.raises(ValueError, match=r"table_nodes: .*too detailed for a table of 4097 nodes.*about \d+ nodes"):
        PoseFollowingEnv(reference=make_reference("helix", turns=2000), table_nodes=4097)
    monkeypatch.setattr(T, "MAX_NODES", 8193)
    with pytest.raises(ValueError, match="split or simplify"):
        make_reference("helix", turns=2000).table()
    # the built-in references meet the tolerance at the default size
    for name in ("sine", "spatial", "helix", "line"):
        r = make_reference(name)
        pos, att = r.table().interpolation_error(r)
        assert r.table().nodes == DEFAULT_NODES and pos < 1e-6 and att < 1e-5


@pytest.mark.parametrize("name", ["helix", "spatial"])
def test_the_search_samples_the_same_curve_as_its_newton_step_and_the_env(name):
    """The closest-point search samples positions alone (``_hermite_position``) and refines with the geometry
    (``_hermite_geometry``): both are the table's interpolant bit for bit (``eval_into``, the curve the env
    evaluates), and the geometry's derivatives are those of that curve (central differences)."""
    from pf_gym.model.references.closest import _hermite_geometry, _hermite_position

    tab = make_reference(name).table()
    data, th0, h = tab.data, tab.theta0, tab.h
    out = np.empty(T.NCH)
    eps = 1e-6
    for th in np.random.default_rng(3).uniform(tab.theta0 + 0.01, tab.thetaf - 0.01, 200):
        p = np.array(_hermite_position(data, th0, h, th))
        g, d1, d2 = (np.array(v) for v in _hermite_geometry(data, th0, h, th))
        T.eval_into(data, th0, h, th, out)
        np.testing.assert_array_equal(p, out[T.P : T.P + 3])
        np.testing.assert_array_equal(g, p)
        plus, minus = (np.array(_hermite_geometry(data, th0, h, th + s * eps)) for s in (1, -1))
        np.testing.assert_allclose(d1, (plus[0] - minus[0]) / (2 * eps), rtol=1e-5, atol=1e-5 * np.abs(d1).max())
        np.testing.assert_allclose(d2, (plus[1] - minus[1]) / (2 * eps), rtol=1e-4, atol=1e-4 * np.abs(d2).max())
