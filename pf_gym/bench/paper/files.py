"""The paper's files of a run: the study's metrics table, the claims (``claims.md``, ``claims.json``), its figures.

Writers for :func:`pf_gym.bench.run.results.save_run` (``pf-gym reproduce`` passes them).
"""

from __future__ import annotations

from pathlib import Path

from pf_gym.bench.paper.claims import claims_markdown
from pf_gym.bench.paper.figures import make_figures
from pf_gym.bench.paper.sections import columns_of
from pf_gym.bench.run.files import atomic_write_text, write_json
from pf_gym.bench.run.results import metrics_markdown


def paper_writers(claims, figures: bool = True) -> tuple:
    """The paper's files of a run, as writers for :func:`pf_gym.bench.run.results.save_run`: ``metrics.md`` with
    the study's columns, ``claims.md`` / ``claims.json`` (when ``claims``), the study's figures (Fig. 1 / Fig. 2)."""

    def paper_metrics(result, out):
        cols = columns_of(result.scenario)
        return {"metrics.md": atomic_write_text(Path(out) / "metrics.md", metrics_markdown(result, columns=cols))}

    def paper_claims(result, out):
        out = Path(out)
        return {
            "claims.md": atomic_write_text(out / "claims.md", "# Claims check\n\n" + claims_markdown(claims) + "\n"),
            "claims.json": write_json(out / "claims.json", claims),
        }

    return (paper_metrics,) + ((paper_claims,) if claims else ()) + ((study_figures,) if figures else ())


def study_figures(result, out) -> dict:
    """The figures of a run of one of the paper's scenarios (``kind``): the Fig. 1 / Fig. 2 analogs, or the
    comparison figure (none without trajectories). Also the ``figures`` hook of the ``kind`` section, so that
    ``pf-gym bench`` on one of these scenarios draws them too."""
    return {f"figures/{p.name}": p for p in make_figures(result, out)} if result.trajectories else {}
