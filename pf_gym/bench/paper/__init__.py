"""``pf-gym reproduce``: the paper's two case studies, its six claims, the design checks and its figures.

* :mod:`~pf_gym.bench.paper.sections` -- ``kind`` and ``[claims]`` of a scenario file (registered with the core here);
* :mod:`~pf_gym.bench.paper.claims` -- the six claims, checked on a run's own numbers;
* :mod:`~pf_gym.bench.paper.checks` -- the design checks that catch a wrong controller (error dynamics,
  designed convergence, origin sensitivity, frame invariance; a problem moved by a rigid motion);
* :mod:`~pf_gym.bench.paper.figures` -- Fig. 1 / Fig. 2 analogs;
* ``scenarios/*.toml`` -- the studies as scenario files (:func:`pf_gym.bench.run.scenario.load_scenario` finds them by name).
"""

from importlib import resources

from pf_gym.bench.paper.files import study_figures
from pf_gym.bench.paper.sections import check_claims, check_kind, claims_of, study_of
from pf_gym.bench.run.scenario import register_builtin_scenarios, register_section

register_section("kind", check_kind, figures=study_figures)
register_section("claims", check_claims)
register_builtin_scenarios(resources.files("pf_gym.bench.paper") / "scenarios")

__all__ = ["claims_of", "study_of"]
