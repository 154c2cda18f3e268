"""Saving a run: results.csv / results.json / metrics.md / claims / trajectories / figures, and re-running a row.

``results.json`` holds everything needed to re-run any row: the scenario as
resolved (every env keyword with its value, every controller keyword), the
seeds, the pf_gym version and git commit. :func:`rerun` runs one row again
from it.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
from pathlib import Path

import baselines
from pf_gym.bench import io
from pf_gym.bench.claims import claims_markdown
from pf_gym.bench.report import metrics_markdown
from pf_gym.envs.config import TaskConfig
from pf_gym.stats import aggregate


def resolved_env(scenario, variant) -> dict:
    """Every ``PoseFollowing-v0`` keyword of a variant with its value (defaults filled in)."""
    kw = scenario.env_kwargs(variant)
    cfg = TaskConfig(**{**kw, "reference": kw.get("reference", "spatial")})
    out = {}
    for f in dataclasses.fields(TaskConfig):
        if not f.init:
            continue
        v = getattr(cfg, f.name)
        if f.name == "reference":
            v = kw.get("reference", "spatial")
        elif f.name == "disturbances":
            v = [{"type": next(k for k, c in _specs().items() if isinstance(d, c)), **dataclasses.asdict(d)} for d in v]
        elif f.name == "inertia":
            v = cfg.inertia.tolist()
        out[f.name] = v
    return out


def _specs():
    from pf_gym.model.disturbances import SPECS

    return SPECS


def resolved_controller(variant) -> dict:
    """The controller keywords of a baseline variant with their defaults filled in."""
    from pf_gym.bench.controllers import parse_spec

    kind, name = parse_spec(variant.controller)
    if kind != "baseline":
        return {"spec": variant.controller}
    sig = inspect.signature(baselines.REGISTRY[name].__init__)
    params = {
        k: p.default for k, p in sig.parameters.items() if k not in ("self", "env") and p.default is not inspect.Parameter.empty
    }
    params.update(variant.params)
    return {
        "spec": variant.controller,
        "params": {k: (v if isinstance(v, (int, float, str, bool, type(None), list)) else repr(v)) for k, v in params.items()},
    }


def save_run(result, out_dir, *, claims=None, figures: bool = True, argv=None, extra: dict | None = None) -> dict:
    """Write the run's files into ``out_dir``; returns ``{name: path}``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = result.scenario
    paths = {}
    rows = result.rows
    paths["results.csv"] = io.write_csv(out / "results.csv", rows)
    doc = {
        "provenance": io.provenance(argv),
        "scenario": sc.to_dict(),
        "source": sc.source,
        "resolved": {v.name: {"env": resolved_env(sc, v), "controller": resolved_controller(v)} for v in sc.variants},
        "seeds": sc.run.seed_list,
        "run": {
            "wall_time_s": result.wall_time,
            "workers": result.workers,
            "backend": result.backend,
            "interrupted": result.interrupted,
            "episodes": len(rows),
            "failed": sum(bool(r.get("failed")) for r in rows),
        },
        "aggregate": aggregate(rows),
        "rows": rows,
        "rerun": "pf_gym.bench.results.rerun('results.json', index) runs row `index` again "
        "(or: env = gym.make('pf_gym/PoseFollowing-v0', **resolved[variant]['env']); env.reset(seed=row['seed'], options=start options)",
    }
    if claims is not None:
        doc["claims"] = claims
    if extra:
        doc.update(extra)
    paths["results.json"] = io.write_json(out / "results.json", doc)
    paths["metrics.md"] = io.atomic_write_text(out / "metrics.md", metrics_markdown(result))
    if claims:
        paths["claims.md"] = io.atomic_write_text(out / "claims.md", "# Claims check\n\n" + claims_markdown(claims) + "\n")
        paths["claims.json"] = io.write_json(out / "claims.json", claims)
    if result.trajectories:
        paths["trajectories.npz"] = io.write_trajectories(out / "trajectories.npz", result.trajectories)
    if figures and result.trajectories:
        from pf_gym.bench.figures import make_figures

        for p in make_figures(result, out):
            paths[f"figures/{p.name}"] = p
    return paths


def rerun(results_json, index: int, record_every: int | None = None) -> dict:
    """Run row ``index`` of a saved ``results.json`` again; returns its new result dict."""
    from pf_gym.bench.controllers import resolve
    from pf_gym.bench.episodes import run_batch
    from pf_gym.bench.scenarios import from_dict

    doc = json.loads(Path(results_json).read_text(encoding="utf-8")) if not isinstance(results_json, dict) else results_json
    row = next(r for r in doc["rows"] if r["index"] == index)
    sc = from_dict(doc["scenario"], doc.get("source", "results.json"), deep=False)
    v = sc.variant(row["variant"])
    env = sc.make_env(v)
    ctrl = resolve(v.controller, env, **v.params)
    opts = sc.start(row["start"]).options(env.config.reference)
    return run_batch(
        env,
        ctrl,
        [opts],
        [row["seed"]],
        record_every=sc.run.record_every if record_every is None else record_every,
        early_time=sc.run.early_time,
        convergence_threshold=sc.run.convergence_threshold,
    )[0]
