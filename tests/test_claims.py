"""The claim checks: each of the six claims passes on rows that bear it out and fails
when the one property it rests on is broken; on real runs of both studies all six pass."""

from __future__ import annotations

import copy

import pytest

from pf_gym.bench.claims import check, check_stability, check_tracking_vs_following, claims_markdown

T = 14.445


def stability_rows():
    rows = []
    theta_conv = {"slow": 0.1, "sinusoidal": 0.2, "fast": 0.3}
    for v, th in theta_conv.items():
        for k, start in enumerate("abcd"):
            rows.append(
                {
                    "variant": v,
                    "start": start,
                    "failed": False,
                    "failure": "",
                    "final_position_error": 2e-4,
                    "final_attitude_error": 1e-4,
                    "final_qe_scalar": -1.0 if start in "bd" else 1.0,
                    "theta_converged": th + 0.01 * k,
                    "theta_dot_error_final": 1e-6,
                    "start_qe_scalar": -0.4 if start in "bd" else 0.5,
                    "path_length": 20.0,
                    "total_rotation": 11.0,
                }
            )
    rows.append({**rows[-1], "variant": "no-lambda-switch", "final_qe_scalar": 1.0, "path_length": 30.0, "total_rotation": 14.0})
    return rows


def tracking_rows():
    base = {
        "failed": False,
        "failure": "",
        "start": "rest",
        "max_transverse_distance_window": 0.4,
        "max_transverse_distance_after": 0.5,
    }
    rows = [
        {
            **base,
            "variant": "tracking",
            "int_position_error": 0.62,
            "theta_dot_min": 1 / T,
            "theta_dot_max": 1 / T,
            "theta_dot_min_disturbed": 1 / T,
            "max_position_error_early": 0.15,
            "final_position_error": 4e-3,
            "theta_dot_error_final": None,
        }
    ]
    for v, ipe, vmin in (("progressive", 0.38, 0.030), ("medium", 0.40, 0.020), ("conservative", 0.45, 0.0135)):
        rows.append(
            {
                **base,
                "variant": v,
                "int_position_error": ipe,
                "theta_dot_min": 1e-4,
                "theta_dot_max": 0.075,
                "theta_dot_min_disturbed": vmin,
                "max_position_error_early": 7e-4,
                "final_position_error": 5e-3,
                "theta_dot_error_final": 3e-5,
            }
        )
    return rows


def by_id(claims):
    return {c["id"]: c["passed"] for c in claims}


def test_stability_claims_pass_on_rows_that_bear_them_out():
    assert by_id(check_stability(stability_rows())) == {1: True, 2: True, 3: True, 4: True}


def _set(rows, variant, start, **kv):
    for r in rows:
        if r["variant"] == variant and (start is None or r["start"] == start):
            r.update(kv)
    return rows


@pytest.mark.parametrize(
    "breaks, failing",
    [
        (lambda r: _set(r, "slow", "c", final_position_error=3e-3), {1}),  # one run does not converge
        (lambda r: _set(r, "fast", "a", failed=True, failure="diverged"), {1, 3}),
        (lambda r: _set(r, "sinusoidal", "b", theta_converged=0.35), {2}),  # faster than 'fast' for start b
        (lambda r: _set(r, "slow", "d", theta_converged=None), {2}),
        (lambda r: _set(r, "sinusoidal", None, theta_dot_error_final=5e-3), {3}),
        (lambda r: _set(r, "no-lambda-switch", "d", final_qe_scalar=-1.0), {4}),  # still reaches −Î
        (lambda r: _set(r, "no-lambda-switch", "d", path_length=19.0), {4}),  # not longer
        (lambda r: _set(r, "no-lambda-switch", "d", total_rotation=10.0), {4}),  # not larger
        (lambda r: _set(r, "fast", "d", start_qe_scalar=0.3), {4}),  # the start must have q_e,w < 0
    ],
)
def test_each_stability_claim_fails_when_its_property_breaks(breaks, failing):
    res = by_id(check_stability(breaks(copy.deepcopy(stability_rows()))))
    assert {k for k, v in res.items() if not v} == failing


def test_tracking_claims_pass_on_rows_that_bear_them_out():
    assert by_id(check_tracking_vs_following(tracking_rows(), timing_law=T)) == {5: True, 6: True}


@pytest.mark.parametrize(
    "breaks, failing",
    [
        (lambda r: _set(r, "tracking", None, int_position_error=0.50), {5}),  # not clearly larger than 0.45
        (lambda r: _set(r, "medium", None, theta_dot_min_disturbed=0.012), {5}),  # ordering broken
        (lambda r: _set(r, "progressive", None, theta_dot_min_disturbed=0.06), {5}),  # hardly slows down
        (lambda r: _set(r, "conservative", None, final_position_error=0.05), {5}),  # does not converge back
        (lambda r: _set(r, "tracking", None, theta_dot_max=0.08), {5}),  # tracking's θ̇ not 1/T
        (lambda r: _set(r, "tracking", None, max_position_error_early=0.005), {6}),  # no visible lag
        (lambda r: _set(r, "medium", None, max_position_error_early=0.05), {6}),  # following lags too
        (lambda r: _set(r, "medium", None, failed=True, failure="diverged"), {5, 6}),
    ],
)
def test_each_tracking_claim_fails_when_its_property_breaks(breaks, failing):
    res = by_id(check_tracking_vs_following(breaks(copy.deepcopy(tracking_rows())), timing_law=T))
    assert {k for k, v in res.items() if not v} == failing


def test_conservative_peak_deviation_is_not_required_to_be_smallest():
    rows = _set(copy.deepcopy(tracking_rows()), "conservative", None, max_transverse_distance_window=0.9)
    assert by_id(check_tracking_vs_following(rows, timing_law=T))[5]


def test_claims_markdown_has_one_line_per_claim():
    md = claims_markdown(check_stability(stability_rows()))
    assert md.count("PASS") == 4 and md.splitlines()[0].startswith("| # | claim")


def test_all_six_claims_pass_on_real_runs():
    from pf_gym.bench.runner import run_scenario
    from pf_gym.bench.scenarios import load_scenario

    results = {
        name: run_scenario(load_scenario(name), progress=False, workers=2) for name in ("tracking-vs-following", "stability")
    }
    claims = check(results["tracking-vs-following"]) + check(results["stability"])
    assert [c["id"] for c in claims] == [5, 6, 1, 2, 3, 4]
    failed = [(c["id"], c["evidence"]) for c in claims if not c["passed"]]
    assert not failed
