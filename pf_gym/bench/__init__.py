"""The benchmark harness: a small core plus one package per study.

* :mod:`pf_gym.bench.run` -- the core: scenario → controllers → episodes → metrics → files
  (:mod:`~pf_gym.bench.run.scenario` the validated scenario files and their study sections,
  :mod:`~pf_gym.bench.run.controllers` controller specs parsed once (:class:`~pf_gym.bench.run.controllers.ControllerSpec`),
  :mod:`~pf_gym.bench.run.episodes` the batched closed loop, :mod:`~pf_gym.bench.run.metrics` the compiled
  per-episode metrics, :mod:`~pf_gym.bench.run.runner` ``run_scenario`` on a backend
  (:mod:`~pf_gym.bench.run.backends`: in-process, a process pool, Ray), :mod:`~pf_gym.bench.run.journal`,
  :mod:`~pf_gym.bench.run.signals`, :mod:`~pf_gym.bench.run.files`, :mod:`~pf_gym.bench.run.provenance`,
  :mod:`~pf_gym.bench.run.results` ``save_run``, :mod:`~pf_gym.bench.run.table` the episodes as Parquet
  (``load_rows``), :mod:`~pf_gym.bench.run.rerun`);
* :mod:`pf_gym.bench.paper` -- ``pf-gym reproduce``: the paper's studies, claims, design checks and figures;
* :mod:`pf_gym.bench.suite` -- ``pf-gym suite``: the named tasks, their time-optimal bounds, the leaderboard;
* :mod:`pf_gym.bench.tune` -- ``pf-gym tune``: equal tuning effort, ``tuned.json``;
* :mod:`pf_gym.bench.speed` -- ``pf-gym speed``;
* :mod:`pf_gym.bench.montecarlo` -- ``pf-gym montecarlo`` and the basin map.

Rules (``tests/package/test_structure.py``): the core imports no study; a study imports the core and never another
study (reading ``tuned.json`` through :mod:`pf_gym.bench.tune.tuned` excepted); ``pf_gym.cli.<command>``
imports its own study. The studies that own sections of a scenario file (the paper's ``kind`` and
``[claims]``, ``[tune]``) register them here, on import; nothing heavy is imported.
"""

from pf_gym.bench import paper, tune  # noqa: F401 - they register their scenario-file sections with the core
from pf_gym.bench.run.journal import load_rows
from pf_gym.bench.run.runner import run_scenario
from pf_gym.bench.run.scenario import Scenario, load_scenario

__all__ = ["Scenario", "load_rows", "load_scenario", "run_scenario"]
