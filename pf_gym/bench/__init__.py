"""Benchmark harness: scenarios, batched episodes, metrics, figures and the paper's claims.

* :mod:`~pf_gym.bench.scenarios` -- TOML scenario files (``load_scenario``), validated on load;
* :mod:`~pf_gym.bench.controllers` -- ``resolve(spec, env, **params)``: baselines, saved models, user objects;
* :mod:`~pf_gym.bench.episodes` -- ``run_batch``: all seeds/starts of one controller as one compiled batch;
* :mod:`~pf_gym.bench.metrics` -- per-episode metrics accumulated at the full control rate;
* :mod:`~pf_gym.bench.runner` -- ``run_scenario``: in-process, ``--workers K`` processes, or Ray;
* :mod:`~pf_gym.stats`, :mod:`~pf_gym.bench.report` -- aggregation and the metrics table;
* :mod:`~pf_gym.bench.claims`, :mod:`~pf_gym.bench.figures` -- the six claims, Fig. 1 / Fig. 2 analogs;
* :mod:`~pf_gym.bench.checks`, :mod:`~pf_gym.bench.invariance` -- the design checks that catch a wrong
  controller (error dynamics, designed convergence, origin sensitivity, frame invariance);
  :mod:`~pf_gym.bench.moved` -- a reference and starts moved by a rigid motion;
* :mod:`~pf_gym.bench.results` -- the files of a run (``save_run``) and ``rerun`` of one row;
* :mod:`~pf_gym.bench.montecarlo` -- random starts with a Wilson interval;
* :mod:`~pf_gym.model.score` -- the composite score.

Nothing heavy is imported here; the ``pf-gym`` command line (:mod:`pf_gym.cli`) drives it all.
"""
